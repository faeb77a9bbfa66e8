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

with each rate less its slow mean (``BIAS_S``: the gyro's bias; over minutes a road vehicle
neither rolls nor pitches on average), and with both angles decaying over ``TAU_S`` (the
integral's drift; a turn lasts seconds). The body's y axis, tilted up by ``phi``, measures
``f_y = cos(phi) a_lat + sin(phi) g``, so the lateral force in the level frame is about
``f_y - g phi``. (The pitch is tracked only for its coupling: on a grade, a yaw turns pitch
into roll.)

A car's roll is a few tenths of a degree per m/s² (real Győr exports, regressing the
gyro-integrated roll on ``v * yaw_rate`` with GNSS speed: 0.36-0.52 °/(m/s²); a textbook roll
gradient is 3-7 °/g), which is within the error of the integrated roll, and correcting it
made the front end's speeds worse on the simulated car-quick drives (RMS error 1.17 -> 1.32
m/s) and on the real exports (4.78 -> 4.96 m/s, mean of five). So the correction is applied
only once the drive shows that the vehicle *leans into* its turns: the regression of ``phi``
on the yaw rate over turning samples is below ``-LEAN_SLOPE_S`` (a car's is positive, about
+0.1 s at 10-20 m/s; a balanced turn at speed ``v`` gives ``-v / g``, -0.5 s at 5 m/s), with
at least ``MIN_TURN_RAD2_S`` of squared yaw rate seen. On the 12 simulated scooter drives the
front end's speed RMS error went 2.85 -> 1.58 m/s, its distance over the truth 0.41-0.79 ->
0.87-1.14, and RMS(error / sigma) 2.8 -> 1.2 (median).
"""
from __future__ import annotations

import numba
import numpy as np

__all__ = ["LeanCompensator"]

#: the decay of the tracked roll and pitch, s (swept on the simulated scooter: 5 s gave a
#: front-end speed RMS error of 1.58 m/s, 15 s 1.73 m/s)
TAU_S = 5.0
#: the time over which the gyro's slow mean (its bias) is taken, s
BIAS_S = 60.0
#: yaw rates above this count as turning for the lean evidence, rad/s
TURN_RATE = 0.1
#: the vehicle leans into turns when roll / yaw rate is below minus this, s
LEAN_SLOPE_S = 0.06
#: and at least this much squared yaw rate over time has been seen, rad²/s
MIN_TURN_RAD2_S = 0.05


@numba.njit(cache=True)
def _track(a_y, w, dt, g, state, tau_s, bias_s, turn_rate, lean_slope, min_turn):
    # state: phi, theta, bias_x, bias_y, sum(phi * wz) dt, sum(wz^2) dt over turns
    phi, th, bx, by, s_pw, s_ww = state[0], state[1], state[2], state[3], state[4], state[5]
    ab = np.exp(-dt / bias_s)
    leak = np.exp(-dt / tau_s)
    out = np.empty(a_y.size)
    leaning = np.empty(a_y.size, np.bool_)
    for i in range(a_y.size):
        wx, wy, wz = w[i, 0], w[i, 1], w[i, 2]
        bx = ab * bx + (1.0 - ab) * wx
        by = ab * by + (1.0 - ab) * wy
        phi, th = leak * (phi + ((wx - bx) + th * wz) * dt), leak * (th + ((wy - by) - phi * wz) * dt)
        if abs(wz) > turn_rate:
            s_pw += phi * wz * dt
            s_ww += wz * wz * dt
        lean = s_ww >= min_turn and s_pw < -lean_slope * s_ww
        leaning[i] = lean
        out[i] = a_y[i] - g * phi if lean else a_y[i]
    state[0], state[1], state[2], state[3], state[4], state[5] = phi, th, bx, by, s_pw, s_ww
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
        self._state = np.zeros(6)
        self.leaning = False    #: whether the last sample was judged to lean into its turn

    @property
    def roll_rad(self) -> float:
        """The tracked roll away from the mounting's level, rad (left side up > 0)."""
        return float(self._state[0])

    def push(self, lateral, gyro_v) -> np.ndarray:
        """The level lateral force for the next samples: ``lateral`` (shape (n,), the lateral
        specific force in the vehicle frame, m/s²) and ``gyro_v`` (shape (n, 3), the angular
        rate in the vehicle frame, rad/s)."""
        a_y = np.ascontiguousarray(lateral, float)
        w = np.ascontiguousarray(gyro_v, float).reshape(-1, 3)
        if a_y.size == 0:
            return a_y.copy()
        out, leaning = _track(a_y, w, self.dt, self.gravity, self._state, TAU_S, BIAS_S, TURN_RATE,
                              LEAN_SLOPE_S, MIN_TURN_RAD2_S)
        self.leaning = bool(leaning[-1])
        return out
