"""A two-wheeler's lean into turns, and the lateral force it hides from the phone.

The turn speed of the along-route dead reckoning is ``a_lat / yaw_rate``, with ``a_lat`` the
lateral specific force in the vehicle frame of the mounting (levelled once, from gravity). A car
body rolls a little *out* of a turn; an e-scooter or a bicycle, and the phone on its handlebar,
leans *into* it, by about ``atan(a_lat / g)`` (a balanced turn: the resultant of gravity and the
centripetal force lies in the vehicle's plane of symmetry). In the leaning frame the lateral
specific force is then close to zero, and the turn speed reads a fraction of the true one: on
the simulated scooter (SIM_VERSION 9) the median turn reading was 0.45 of the true speed.

:class:`LeanCompensator` follows the vehicle frame's roll ``phi`` and pitch ``theta`` away from
the mounting's level with the gyro (small angles, Euler-angle rates of the ZYX convention):

    phi'   = w_x + theta * w_z
    theta' = w_y - phi * w_z

with each rate less the gyro's bias. A vehicle that goes straight is upright and does not roll
(the yaw rate below ``STRAIGHT_RATE`` and the roll rate, averaged over ``ROLL_QUIET_S``, below
``ROLL_QUIET``): there the angles decay over ``STRAIGHT_TAU_S`` and the bias is what the rates
read (over ``BIAS_S``); in a turn the angles are held, decaying over ``TAU_S`` only. The body's
y axis, tilted up by ``phi``, measures ``f_y = cos(phi) a_lat + sin(phi) g``, so the lateral
force in the level frame is about ``f_y - g phi``. (The pitch is tracked only for its coupling:
on a grade, a yaw turns pitch into roll.)

A car's roll is a few tenths of a degree per m/s² (real Győr exports, regressing the
gyro-integrated roll on ``v * yaw_rate`` with GNSS speed: 0.36-0.52 °/(m/s²); a textbook roll
gradient is 3-7 °/g), which is within the error of the integrated roll (a levelling pitched by
1° already turns 2 % of the yaw rate into roll): correcting it always made the front end's speeds
worse on the simulated car-quick drives (RMS error 1.17 -> 1.32 m/s) and on the real exports
(4.78 -> 4.96 m/s, mean of five). So the correction is applied only once the drive shows that
the vehicle *leans into* its turns: over the turning samples, the level lateral force follows
the yaw rate better than the force as read (their cosines with the yaw rate, both low-passed
over ``SMOOTH_S``, differ by more than ``LEAN_MARGIN``), with at least ``MIN_TURN_RAD2_S`` of
squared yaw rate seen. In a car the force as read follows the yaw rate already (cosine
0.91-0.99, the level one within 0.03 of it: 16 simulated car-quick, 12 car and the five real
exports); on a leaning scooter it hardly does (0.22-0.51 against 0.86-0.93 level, 12 simulated
drives); once judged to lean, a drive stays so until the level force's lead halves. On those
12 scooter drives the front end's speed RMS error went 2.85 -> 2.01 m/s (see ``TAU_S``; 1.87
with the speed filter's mounting-yaw noise, :class:`strapdown.speed_filter.SpeedFilter`); no
car drive was judged to lean.
"""
from __future__ import annotations

import numba
import numpy as np

__all__ = ["LeanCompensator"]

#: the decay of the tracked roll and pitch in a turn, s. Two test beds pull apart: a phone on
#: a handlebar turns with the steering, whose angle and wobble leak into the roll axis, so the
#: simulated scooter wants a short memory (front-end speed RMS error over 12 drives, m/s, 2.85
#: uncorrected: 1.79 / 1.94 / 2.01 / 2.16 at 5 / 10 / 15 / 30 s); a balanced lean held through
#: 4 s corners (the synthetic drive of the tests) wants a long one (1.29 uncorrected: 1.9 /
#: 1.2 / 0.9 / 0.5). 15 s improves both
TAU_S = 15.0
#: the time over which the gyro's bias is taken, s, from the samples where the vehicle goes
#: straight and upright only
BIAS_S = 60.0
#: yaw rates above this count as turning for the lean evidence, rad/s
TURN_RATE = 0.1
#: the vehicle leans into turns when the level lateral force follows the yaw rate better
#: than the force as read, by this much (the difference of their cosines with the yaw rate)
LEAN_MARGIN = 0.2
#: the low-pass (one pole, s) of the forces and the yaw rate compared over turns
SMOOTH_S = 0.5
#: below this yaw rate (low-passed, rad/s) the vehicle goes straight, and the tracked roll
#: decays over STRAIGHT_TAU_S (s)
STRAIGHT_RATE = 0.05
STRAIGHT_TAU_S = 2.0
#: and the roll rate, low-passed over ROLL_QUIET_S (a rider's sway, at 0.4-1 Hz, averages
#: out), is below ROLL_QUIET (rad/s): the roll has settled
ROLL_QUIET = 0.02
ROLL_QUIET_S = 2.0
#: and at least this much squared yaw rate over time has been seen, rad²/s
MIN_TURN_RAD2_S = 0.02


@numba.njit(cache=True)
def _track(a_y, w, dt, g, state, p):
    # state: phi, theta, bias_x, bias_y, the low-passed lateral force (as read, and level
    # if leaning) and yaw rate, and over turning samples the sums of their products
    phi, th, bx, by = state[0], state[1], state[2], state[3]
    fl, cl, wl, pl = state[4], state[5], state[6], state[12]
    s_fw, s_ff, s_cw, s_cc, s_ww = state[7], state[8], state[9], state[10], state[11]
    tau_s, bias_s, turn_rate, margin, min_turn, smooth_s, straight_rate, straight_tau_s, roll_quiet = \
        p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    ab = np.exp(-dt / bias_s)
    leak_turn = np.exp(-dt / tau_s)
    leak_straight = np.exp(-dt / straight_tau_s)
    al = np.exp(-dt / smooth_s)
    aq = np.exp(-dt / p[9])
    lean = state[13] > 0.5
    out = np.empty(a_y.size)
    leaning = np.empty(a_y.size, np.bool_)
    for i in range(a_y.size):
        wx, wy, wz = w[i, 0], w[i, 1], w[i, 2]
        # a vehicle that goes straight is upright and does not roll: there the roll decays
        # fast, and the gyro's bias is what the roll and pitch rates read; in a turn the roll
        # is held (it decays over tau_s only) and the bias kept (a slow mean taken through the
        # turns would carry their roll rates: a fifth of a lean lost on 4 s corners)
        pl = aq * pl + (1.0 - aq) * (wx - bx)
        straight = abs(wl) < straight_rate and abs(pl) < roll_quiet
        if straight:
            bx = ab * bx + (1.0 - ab) * wx
            by = ab * by + (1.0 - ab) * wy
        leak = leak_straight if straight else leak_turn
        phi, th = leak * (phi + ((wx - bx) + th * wz) * dt), leak * (th + ((wy - by) - phi * wz) * dt)
        level = a_y[i] - g * phi
        fl = al * fl + (1.0 - al) * a_y[i]
        cl = al * cl + (1.0 - al) * level
        wl = al * wl + (1.0 - al) * wz
        if abs(wl) > turn_rate:
            s_fw += fl * wl * dt
            s_ff += fl * fl * dt
            s_cw += cl * wl * dt
            s_cc += cl * cl * dt
            s_ww += wl * wl * dt
        if s_ww >= min_turn and s_ff > 0.0 and s_cc > 0.0:
            # with hysteresis: once leaning, until the level force's lead halves
            gain = s_cw / np.sqrt(s_cc * s_ww) - s_fw / np.sqrt(s_ff * s_ww)
            lean = gain > (0.5 * margin if lean else margin)
        leaning[i] = lean
        out[i] = level if lean else a_y[i]
    state[0], state[1], state[2], state[3] = phi, th, bx, by
    state[4], state[5], state[6], state[12] = fl, cl, wl, pl
    state[7], state[8], state[9], state[10], state[11] = s_fw, s_ff, s_cw, s_cc, s_ww
    state[13] = 1.0 if lean else 0.0
    return out, leaning


class LeanCompensator:
    """The lateral specific force of a vehicle that may lean into its turns, sample by
    sample (any chunking gives the same output).

    Parameters
    ----------
    rate_hz : float
        The samples' uniform rate.
    gravity : float
        The magnitude of gravity the levelling used, m/s².
    """

    def __init__(self, rate_hz: float, gravity: float):
        self.dt = 1.0 / float(rate_hz)
        self.gravity = float(gravity)
        self._state = np.zeros(14)
        self.leaning = False    #: whether the last sample was judged to lean into its turn
        self.n_leaning = 0      #: samples judged to lean so far

    @property
    def roll_rad(self) -> float:
        """The tracked roll away from the mounting's level, rad (left side up > 0)."""
        return float(self._state[0])

    def turn(self, d_rad: float) -> None:
        """The vehicle frame turned by ``d_rad`` about the vertical (a refined mounting yaw):
        the tracked roll and pitch, and the gyro's bias, turn with it."""
        c, s = np.cos(d_rad), np.sin(d_rad)
        for i, j in ((0, 1), (2, 3)):
            x, y = self._state[i], self._state[j]
            self._state[i], self._state[j] = c * x + s * y, -s * x + c * y

    def push(self, lateral, gyro_v) -> np.ndarray:
        """The level lateral force for the next samples: ``lateral`` (shape (n,), the lateral
        specific force in the vehicle frame, m/s²) and ``gyro_v`` (shape (n, 3), the angular
        rate in the vehicle frame, rad/s)."""
        a_y = np.ascontiguousarray(lateral, float).reshape(-1)
        w = np.ascontiguousarray(gyro_v, float)
        if w.shape != (a_y.size, 3):
            raise ValueError(f"the angular rate has shape {w.shape}, expected ({a_y.size}, 3)")
        if a_y.size == 0:
            return a_y.copy()
        if not (np.all(np.isfinite(a_y)) and np.all(np.isfinite(w))):
            raise ValueError("the lateral force or the angular rate holds NaN or inf")
        p = np.array([TAU_S, BIAS_S, TURN_RATE, LEAN_MARGIN, MIN_TURN_RAD2_S, SMOOTH_S, STRAIGHT_RATE,
                      STRAIGHT_TAU_S, ROLL_QUIET, ROLL_QUIET_S])
        out, leaning = _track(a_y, w, self.dt, self.gravity, self._state, p)
        self.leaning = bool(leaning[-1])
        self.n_leaning += int(np.count_nonzero(leaning))
        return out
