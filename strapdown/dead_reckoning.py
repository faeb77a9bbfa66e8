"""Dead-reckoning baselines.

- :func:`free_inertial` is the paper's baseline: level from a stationary start, heading
  from outside (first GNSS course or the route direction), then free strapdown
  integration. On a phone IMU it drifts by kilometres within minutes; it is meant to.
- :func:`along_route_dead_reckoning` is the baseline a practitioner would pick: it
  integrates the vehicle's forward specific force to speed and distance along the track,
  using the phone-to-vehicle yaw mounting angle estimated from the data, zero-velocity
  updates when the vehicle stands, and the non-holonomic constraint (a car neither slides
  sideways nor jumps; in a turn its lateral acceleration is speed times yaw rate, which
  measures speed).
"""
from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np
from scipy import signal
from scipy.spatial.transform import Rotation

from .kalman import correct, predict
from .lean import LeanCompensator
from .mechanization import Trajectory, mechanize
from .preprocess import estimate_gravity, preprocess_uniform
from .rotations import level_rotation
from .stationary import StillnessModel, calibrate_stillness, detect_stationary

__all__ = ["MountingEstimate", "estimate_mounting_yaw", "detect_remounts", "free_inertial",
           "level_frame_dead_reckoning", "LevelFrameResult",
           "AlongRouteResult", "along_route_dead_reckoning", "SpeedFilter"]


def _rate(time_s) -> float:
    t = np.asarray(time_s, float)
    if t.size < 2:
        raise ValueError("at least 2 samples are needed")
    return float((t.size - 1) / (t[-1] - t[0]))


def _lowpass(x, cutoff_hz, rate_hz):
    if cutoff_hz >= 0.45 * rate_hz:
        return np.asarray(x, float)
    sos = signal.butter(2, cutoff_hz, fs=rate_hz, output="sos")
    return signal.sosfiltfilt(sos, x, axis=0)


class MountingEstimate(NamedTuple):
    """How the phone sits in the vehicle."""

    gravity_b: np.ndarray  #: shape (3,), gravity reaction in the phone frame, m/s²
    mat_lb: np.ndarray     #: shape (3, 3), phone -> level frame (roll and pitch)
    yaw_rad: float         #: yaw of the vehicle's forward axis in the level frame, rad
    method: str            #: 'straights+turns', 'straights+starts', 'straights+weak turns', 'turns' or 'unknown'
    n_samples: int         #: samples that carried the estimate
    #: 1-sigma of the yaw, rad (the principal axis' or the turns' spread); a mounting made
    #: by hand, without one, gets 0.1 rad (6°: the first minute's yaw error on four of the five
    #: real Győr exports was 1-4°, on the fifth 34°)
    yaw_sd_rad: float = 0.1

    @property
    def mat_vb(self) -> np.ndarray:
        """phone -> vehicle frame (x forward, y left, z up)."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        rz_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        return rz_t @ self.mat_lb


#: the bounds of a mounting's yaw sd, rad: below 1° the levelling and the holder's give are
#: larger; above 30° the estimate is no more than a sign
YAW_SD_MIN = float(np.radians(1.0))
YAW_SD_MAX = float(np.radians(30.0))


def estimate_mounting_yaw(time_s, accel_b, gyro_b, *, stationary=None,
                          min_turn_rate: float = 0.08) -> MountingEstimate:
    """Estimate the phone's mounting in the vehicle from a drive.

    Roll and pitch come from the mean specific force of the stretches without rotation
    (:func:`estimate_gravity` with ``mean_of="straights"``). The yaw axis comes from the
    straight stretches: there the horizontal acceleration is the forward one (accelerating
    and braking), so its principal axis is the vehicle's x axis. Its sign comes from turns
    (lateral acceleration is ``v * yaw_rate`` with ``v >= 0``, so the regression of the
    horizontal acceleration on the yaw rate points left) or, without turns, from the
    accelerations that follow stops, or, without either, from a sign test on turns too few
    or too gentle for the regression (:func:`_sign_from_weak_turns`, ``method``
    ``'straights+weak turns'``). A drive of turns only uses the turn regression. With
    neither turns (firm or gentle) nor stops the forward axis is found but not its sign: ``method`` is then
    ``'unknown'`` and the yaw is one of two opposite guesses, which no caller should trust
    (:func:`along_route_dead_reckoning` then reports a speed sd of ``UNKNOWN_SPEED_SD``).
    """
    t = np.asarray(time_s, float)
    accel_b = np.asarray(accel_b, float)
    gyro_b = np.asarray(gyro_b, float)
    fs = _rate(t)
    g_b = estimate_gravity(accel_b, gyro_b, rate_hz=fs, mean_of="straights")
    mat_lb = level_rotation(g_b)
    a_l = _lowpass(accel_b @ mat_lb.T, 0.5, fs)
    w_l = _lowpass(gyro_b @ mat_lb.T, 0.5, fs)
    wz = w_l[:, 2]
    turning = np.abs(wz) > min_turn_rate
    straight = np.abs(wz) < 0.2 * min_turn_rate
    yaw_turns = None
    if turning.sum() > 5 * fs:
        x = a_l[turning, :2] * wz[turning, None]
        d = x.sum(axis=0)
        yaw_turns = float(np.arctan2(d[1], d[0]) - np.pi / 2)
        # its sd from the spread across the direction of d, in one-second blocks
        u = d / max(np.linalg.norm(d), 1e-12)
        blk = np.flatnonzero(turning) // max(1, int(round(fs)))
        perp = np.bincount(blk - blk.min(), weights=x @ np.array([-u[1], u[0]]))
        turns_sd = float(np.sqrt(np.sum(perp ** 2)) / max(np.linalg.norm(d), 1e-12))
    # On straights the horizontal acceleration is the forward one (braking, accelerating):
    # its principal axis is the forward axis, free of any correlation between speed changes
    # and turns. The turns (or the starts after stops) give its sign.
    h = a_l[straight, :2]
    if straight.sum() > 10 * fs and np.sum(h ** 2) / straight.sum() > 0.05 ** 2:
        _, sv, vt = np.linalg.svd(h - h.mean(axis=0), full_matrices=False)
        ax = vt[0]
        # the principal axis' sampling sd: l1 l2 / ((l1 - l2)^2 n), with one independent
        # sample per second of the 0.5 Hz low-passed force
        l1, l2 = sv[0] ** 2, sv[1] ** 2
        yaw_sd = float(np.sqrt(l1 * l2 / max((l1 - l2) ** 2, 1e-12) / (straight.sum() / fs)))
        if yaw_turns is not None:
            ref = np.array([np.cos(yaw_turns), np.sin(yaw_turns)])
            method = "straights+turns"
        else:
            ref, n_starts = _sign_from_starts(t, accel_b, gyro_b, a_l, stationary, fs)
            method = "straights+starts" if n_starts and np.linalg.norm(ref) > 0 else "unknown"
            if method == "unknown":
                s = _sign_from_weak_turns(a_l, wz, ax, straight, fs, 0.5 * min_turn_rate)
                if s != 0:
                    ref, method = s * ax, "straights+weak turns"
            # else the axis is known, its sign is not: say so
        if np.dot(ax, ref) < 0:
            ax = -ax
        return MountingEstimate(g_b, mat_lb, float(np.arctan2(ax[1], ax[0])), method,
                                int(straight.sum()), float(np.clip(yaw_sd, YAW_SD_MIN, YAW_SD_MAX)))
    if yaw_turns is not None:
        return MountingEstimate(g_b, mat_lb, float(np.angle(np.exp(1j * yaw_turns))), "turns",
                                int(turning.sum()), float(np.clip(turns_sd, YAW_SD_MIN, YAW_SD_MAX)))
    raise ValueError("cannot estimate the mounting yaw: the drive has neither turns nor "
                     "straight stretches with accelerations")


#: the sign test of :func:`_sign_from_weak_turns`: how many times its spread the summed
#: evidence must be, over at least ``WEAK_TURN_MIN_S`` of turning, in blocks of
#: ``WEAK_TURN_BLOCK_S`` (the force and the rate are low-passed at 0.5 Hz: neighbouring seconds
#: share their error). On the five real Győr exports, their first 60-120 s: the two that no
#: start or turn signed at 60 s (rsq_q2-01 and rsq_q3-01, both setting off rolling, with less
#: than 5 s above 0.08 rad/s for the turn regression; their unsigned guess was the wrong one)
#: give 2.3 and 2.2 times the spread for the sign of the whole drive's mounting; the others,
#: signed by their turns, 1.6 to 3.0, none of the wrong sign
WEAK_TURN_SIGN_T = 2.0
WEAK_TURN_MIN_S = 3.0
WEAK_TURN_BLOCK_S = 2.0


def _sign_from_weak_turns(a_l, wz, ax, straight, fs, rate):
    """The forward sign of the axis ``ax`` (+1, -1, or 0 for "the turns do not tell") from
    turns too few or too gentle for the turn regression: in a turn the lateral force is
    ``v * yaw_rate`` with ``v >= 0``, so ``(a . left(ax)) * yaw_rate`` is positive when ``ax``
    points forward. The lateral force and the yaw rate of the ``straight`` samples (a tilt
    left in the levelling, the road's crossfall, a gyroscope bias) are taken off first: one
    bend of one sign would read them as a turn. Summed per block, the sum must be
    ``WEAK_TURN_SIGN_T`` times its spread, ``sqrt(sum of squares)`` of the blocks' sums."""
    left = np.array([-ax[1], ax[0]])
    lat = a_l[:, :2] @ left
    lat0, w0 = (float(np.mean(lat[straight])), float(np.median(wz[straight]))) if straight.any() else (0.0, 0.0)
    turning = np.abs(wz - w0) > rate
    if turning.sum() < WEAK_TURN_MIN_S * fs:
        return 0
    x = (lat[turning] - lat0) * (wz[turning] - w0)
    blk = np.flatnonzero(turning) // max(1, int(round(WEAK_TURN_BLOCK_S * fs)))
    c = np.bincount(blk - blk.min(), weights=x)
    spread = float(np.sqrt(np.sum(c ** 2)))
    if spread <= 0.0 or abs(c.sum()) < WEAK_TURN_SIGN_T * spread:
        return 0
    return 1 if c.sum() > 0 else -1


def _sign_from_starts(t, accel_b, gyro_b, a_l, stationary, fs):
    """Mean horizontal acceleration in the 5 s after each stop: the vehicle sets off forward."""
    if stationary is None:
        stationary = detect_stationary(t, accel_b, gyro_b)
    ends = np.flatnonzero(np.diff(np.asarray(stationary, int)) == -1)
    acc = np.zeros(2)
    for e in ends:
        acc += a_l[e + 1:min(e + 1 + int(5 * fs), t.size), :2].sum(axis=0)
    return acc, int(ends.size)


def free_inertial(time_s, accel_b, gyro_b, *, lat0_rad: float, lon0_rad: float, h0_m: float = 0.0,
                  heading0_rad: float, mounting: MountingEstimate | None = None,
                  align_s: float = 2.0, with_height: bool = False) -> Trajectory:
    """The paper's dead-reckoning baseline: align, then integrate freely.

    Roll and pitch come from the mean specific force over the first ``align_s`` seconds
    (the vehicle is assumed to stand). The vehicle's initial heading ``heading0_rad``
    (clockwise from north; from the first GNSS course or the route direction) is turned
    into the phone's by the mounting yaw. The start is at rest.
    """
    t = np.asarray(time_s, float)
    accel_b = np.asarray(accel_b, float)
    n0 = max(2, int(np.searchsorted(t, t[0] + align_s)))
    mat_lb = level_rotation(accel_b[:n0].mean(axis=0))
    if mounting is None:
        mounting = estimate_mounting_yaw(t, accel_b, gyro_b)
    yaw_v = np.pi / 2 - heading0_rad
    # C_nb = Rz(yaw_v) Rz(-yaw_mount) C_lb
    rot = Rotation.from_euler("z", yaw_v - mounting.yaw_rad) * Rotation.from_matrix(mat_lb)
    return mechanize(t, gyro_b, accel_b, lat0_rad=lat0_rad, lon0_rad=lon0_rad, h0_m=h0_m,
                     vel0_n=(0.0, 0.0, 0.0), attitude0=rot, with_height=with_height)


class LevelFrameResult(NamedTuple):
    time_s: np.ndarray   #: shape (n,), s
    east_m: np.ndarray   #: shape (n,), m from the start
    north_m: np.ndarray  #: shape (n,), m from the start


def level_frame_dead_reckoning(time_s, accel_b, gyro_b, *, heading0_rad: float,
                               mounting: MountingEstimate | None = None) -> LevelFrameResult:
    """The paper's dead reckoning as its text describes it: the samples are rotated to the
    level frame of P (z along gravity, gravity subtracted), the heading is integrated from
    the vertical rate, and the horizontal acceleration, turned by that heading, is
    integrated twice from rest. Tilt comes from gravity, not from the gyros, so it does not
    drift; heading and velocity do.
    """
    t = np.asarray(time_s, float)
    accel_b = np.asarray(accel_b, float)
    gyro_b = np.asarray(gyro_b, float)
    if mounting is None:
        mounting = estimate_mounting_yaw(t, accel_b, gyro_b)
    a_v = accel_b @ mounting.mat_vb.T
    w_v = gyro_b @ mounting.mat_vb.T
    dt = np.diff(t, prepend=t[0])
    yaw = (np.pi / 2 - heading0_rad) + np.cumsum(w_v[:, 2] * dt)
    c, s = np.cos(yaw), np.sin(yaw)
    a_e = c * a_v[:, 0] - s * a_v[:, 1]
    a_n = s * a_v[:, 0] + c * a_v[:, 1]
    v_e, v_n = np.cumsum(a_e * dt), np.cumsum(a_n * dt)
    return LevelFrameResult(t, np.cumsum(v_e * dt), np.cumsum(v_n * dt))


#: the speed sigma of a dead reckoning that cannot know its speed (the mounting's sign is
#: unknown), m/s
UNKNOWN_SPEED_SD = 30.0


class SpeedFilter:
    """The two-state Kalman filter of :func:`along_route_dead_reckoning` (speed along the
    track, forward-accelerometer bias), one decimated sample at a time; the batch function
    and :class:`strapdown.StreamingAlongRouteDR` share it.
    """

    #: a stationary flag is believed only when the predicted speed is within this many
    #: sigmas of zero (at most ``ZUPT_GATE_MAX_MPS``), or below ``ZUPT_GATE_MPS``: a car
    #: doing 20 m/s a moment ago is not
    #: standing, whatever a quiet accelerometer suggests (smooth, pre-filtered or low-rate
    #: data; an innovation gate as in any Kalman filter, Bar-Shalom et al. 2001 §5.4).
    #: Three sigmas (99.7 % of true stops pass when the sigma is honest): with four, the
    #: real export rsq_q1-00 resampled to 25 and 10 Hz took a quiet second at 4.5 m/s
    #: (sigma 1.1) for a stop, its speed went to zero with a 2 cm/s sigma, and RMS(speed
    #: error / sigma) while moving was 12; with three it is 1.4, as at the native rate, and
    #: no stationary agreement on the five exports changes (python -m fusion.benchmark real-dr)
    ZUPT_GATE_SIGMA = 3.0
    ZUPT_GATE_MPS = 3.0
    ZUPT_GATE_MAX_MPS = 6.0

    #: nor when the forward specific force has changed by more than this between the last
    #: ``STILL_ACCEL_S`` and the one before: a car setting off smoothly is not standing,
    #: whatever a quiet (smoothed, low-rate) accelerometer suggests. A change, not a level:
    #: a stop on a slope, or a filter whose bias went wrong, still passes
    STILL_ACCEL_MPS2 = 0.25
    STILL_ACCEL_S = 1.0
    #: where the speed is unknown (its sigma above ``CONFIRM_ABOVE_SD_MPS``: no stop or turn
    #: has told it yet) the gate says nothing, and a quiet accelerometer alone is weak
    #: evidence: a car cruising on a smooth road at 10 Hz, low-passed at 1 Hz, is as quiet as
    #: a standing one for a second or two (real export rsq_q3-01 so degraded: a stop taken at
    #: 9.7 m/s with the speed unknown held the speed near zero, its sigma small, for 20 s, and
    #: the front end covered 14 % of the GNSS distance). A stop is then believed only once the
    #: stationary flag has been on for ``STOP_CONFIRM_S`` (after the detector's own run of about
    #: a second; the detector's false runs on the five exports so degraded last 0.9-2.6 s but one
    #: of 16.6 s, at a known speed the gate refuses; meanwhile the speed is predicted as before),
    #: unless the speed relative to the start (the integrated forward force less the bias
    #: estimate, known where the absolute speed is not) never left ``STOP_CONFIRM_MOVE_MPS`` of
    #: zero: a vehicle that may not have moved yet, as at the start of most drives (waiting there
    #: cost the simulated ``car``'s validation drives 2 m of mean error, 6.4 -> 8.4 m: their first
    #: stops are short). A dead reckoning started again mid-drive (a remount, a wrong sign) is
    #: told that it may be moving (``may_be_at_rest=False``), and waits too
    CONFIRM_ABOVE_SD_MPS = 5.0
    STOP_CONFIRM_S = 3.0
    STOP_CONFIRM_MOVE_MPS = 1.5
    #: the time over which successive non-holonomic speed readings share their error, s
    NHC_CORR_S = 0.5
    #: the forward-accelerometer bias before any stop, 1 sigma, m/s². The batch filter alone
    #: would do better with less: its levelling takes gravity from the whole stretch, and a
    #: turn-on bias is subtracted with gravity (the real Győr exports, native rate, speed RMS
    #: error against GNSS, m/s, rsq_q1-00 / q2-00 / q2-01 / q3-01 / test-00: 0.3 gives
    #: 3.53 / 1.28 / 5.23 / 1.74 / 2.08, 0.05 gives 3.16 / 0.75 / 4.32 / 1.26 / 2.00). But the
    #: front end that ``locate`` runs levels with the gravity of its warm-up (the first
    #: ``warmup_s`` of samples, driving included), whose error is a real forward bias: with
    #: 0.05 its distance over the truth on six simulated car-quick drives fell from 0.91-1.03
    #: to 0.61-0.95, so 0.3 stays
    INITIAL_BIAS_SD = 0.3
    #: a turn's speed ``a_lat / yaw_rate`` is read only where the lateral specific force is at
    #: least this, m/s²: below it the force is the road's crossfall (2.5-3 % tilts gravity
    #: by 0.25-0.3 m/s² sideways) and the levelling's error, not the turn, and the ratio says
    #: "slow" whatever the speed. A phone on a scooter's handlebar turns with the steering,
    #: whose wobble gives yaw rates of 0.1-0.2 rad/s at no lateral force: with an unknown
    #: speed (no stop seen yet) one such reading set it to zero. Swept (speed RMS error
    #: m/s, 0 / 0.2 / 0.3 / 0.4 / 0.6): 12 simulated scooter drives 4.03 / 2.28 / 2.19 /
    #: 2.09 / 1.95, 16 car-quick 0.50 / 0.50 / 0.51 / 0.51 / 0.56; the real Győr exports
    #: within 0.05 m/s of each other, except rsq_q2-01 4.32 -> 4.11 at 0.6
    NHC_MIN_LAT_MPS2 = 0.3
    #: a mounting yaw off by ``e`` reads ``e * a_lat`` of the lateral force as forward, one-signed
    #: through a turn: in turns the speed's prediction gets the variance ``(k sd_yaw a_lat)^2 dt
    #: TURN_CORR_S`` (the mounting's own yaw sd, ``MountingEstimate.yaw_sd_rad``, times
    #: ``YAW_SD_GAIN`` = k), so that a speed reading in a turn corrects the speed rather than
    #: teaching the bias a forward error that is the turn's (real export rsq_q2-01: a bias of
    #: -0.24 m/s² learned in one turn ran the speed from 8 to 35 m/s on the straight after).
    #: The yaw sd assumes one independent sample per second; the first minute's yaw of the five
    #: real Győr exports was off by 0.4-3.4 times it. Front end, speed RMS error against GNSS, m/s,
    #: rsq_q1-00 / q2-00 / q2-01 / q3-01 / test-00: k = 0: 3.03 / 1.54 / 10.23 / 6.94 / 2.15,
    #: 1: 3.02 / 1.33 / 9.96 / 6.70 / 2.14, 2: 2.99 / 1.14 / 9.53 / 6.19 / 2.12, 3: 2.96 / 1.20 /
    #: 9.16 / 5.60 / 2.07; RMS(error / sigma) median 1.38 / 1.15 / 0.94 / 0.84. The simulated
    #: mountings are good to 1° (the floor): 16 car-quick drives 1.17 m/s at every k, 6 car 0.77
    #: -> 0.76, 12 scooter 2.01 -> 1.87 at k = 3
    TURN_CORR_S = 5.0
    YAW_SD_GAIN = 3.0

    def __init__(self, *, initial_speed_sd: float, accel_noise: float = 0.3, bias_walk: float = 2e-3,
                 zupt_sd: float = 0.02, nhc_min_turn_rate: float = 0.12, nhc_sd_rel: float = 0.25,
                 wheelbase_prior: tuple | None = None, yaw_sd: float = 0.0, may_be_at_rest: bool = True):
        self.yaw_sd = yaw_sd
        # the state: speed, forward-accelerometer bias and, with a wheelbase prior (the axle
        # echo of :mod:`strapdown.axle_echo` is then read), the wheelbase
        n = 2 if wheelbase_prior is None else 3
        self.x = np.zeros(n)
        self.zupt = False            #: whether the last step applied a zero-velocity update
        self.echo = False            #: whether the last echo reading was applied
        self._recent = deque()       # (dt, forward specific force) over the last STILL_ACCEL_S
        self._older = deque()        # and over the STILL_ACCEL_S before
        self._sums = [0.0, 0.0, 0.0, 0.0]   # dt and dt * force, recent then older
        self.P = np.diag([initial_speed_sd ** 2, self.INITIAL_BIAS_SD ** 2])
        if wheelbase_prior is not None:
            self.x[2] = float(wheelbase_prior[0])
            self.P = np.diag([initial_speed_sd ** 2, self.INITIAL_BIAS_SD ** 2, float(wheelbase_prior[1]) ** 2])
        self.accel_noise, self.bias_walk = accel_noise, bias_walk
        self.nhc_min_turn_rate, self.nhc_sd_rel = nhc_min_turn_rate, nhc_sd_rel
        self._R_z = np.array([[zupt_sd ** 2]])
        self._H_v = np.eye(1, n)
        self._still_s = 0.0          # how long the stationary flag has been on, s
        self._u = 0.0                # the speed relative to the start (integrated forward force), m/s
        self._moved = not may_be_at_rest   # whether it ever left STOP_CONFIRM_MOVE_MPS of zero

    @property
    def yaw_sd(self) -> float:
        """The mounting's yaw sd, rad (see ``YAW_SD_GAIN``); 0 for none."""
        return self._yaw_sd

    @yaw_sd.setter
    def yaw_sd(self, value) -> None:
        v = float(value)
        if not (np.isfinite(v) and v >= 0.0):
            raise ValueError(f"the mounting's yaw sd must be finite and >= 0 (got {value!r})")
        self._yaw_sd = v

    @property
    def wheelbase(self) -> tuple | None:
        """(mean, sd) of the wheelbase, m, or None without the axle echo."""
        return None if self.x.size < 3 else (float(self.x[2]), float(np.sqrt(self.P[2, 2])))

    def echo_update(self, autocorr, rate_hz: float) -> bool:
        """Read the axle echo from one window's autocorrelation (:class:`strapdown.axle_echo.AxleEcho`)
        and apply it as a measurement of ``speed / wheelbase``; returns whether it was."""
        from . import axle_echo as ae

        self.echo = False
        if self.x.size < 3 or self.zupt:
            return False
        x, P = self.x, self.P
        v, L = float(x[0]), float(x[2])
        f = ae.echo_reading(autocorr, rate_hz, v, float(np.sqrt(P[0, 0])), L, float(np.sqrt(P[2, 2])))
        if f is None:
            return False
        # h(x) = v / L, linearised about the prediction (an extended Kalman step); where the
        # speed is unknown the prediction is far off, so the step starts from the reading
        # itself: v0 = f L (the wheelbase's prior gives the scale)
        broad = np.sqrt(P[0, 0]) > ae.BROAD_SD_MPS
        v0 = f * L if broad else v
        H = np.array([[1.0 / L, 0.0, -v0 / L ** 2]])
        # the noise follows the prediction h(x_lin), not the reading: weighting by the reading
        # would favour low ones (as for the turn speed above)
        r = (ae.REL_SD * v0 / L) ** 2 * ae.OVERLAP
        # with h linearised at v0: z - h(v0) + H x0 is the reading of H x
        z = f - v0 / L + H[0] @ np.array([v0, x[1], L])
        y = z - float(H[0] @ x)
        S = float(H[0] @ P @ H[0]) + r
        if not broad and y * y > ae.GATE_SIGMA ** 2 * S:
            return False
        x, P, _, _ = correct(x, P, [z], H, np.array([[r]]))
        if x[0] < 0:
            x = x.copy()
            x[0] = 0.0
        self.x, self.P = x, P
        self.echo = True
        return True

    @property
    def speed(self) -> float:
        return float(self.x[0])

    def _push_force(self, dt: float, f: float) -> None:
        """Keep the forward specific force of the last two ``STILL_ACCEL_S`` spans."""
        # (plain floats: this runs at every decimated sample)
        rs, rf, os_, of = self._sums
        self._recent.append((dt, f))
        rs, rf = rs + dt, rf + dt * f
        lim = self.STILL_ACCEL_S
        while self._recent and rs - self._recent[0][0] >= lim:
            d0, f0 = self._recent.popleft()
            rs, rf = rs - d0, rf - d0 * f0
            self._older.append((d0, f0))
            os_, of = os_ + d0, of + d0 * f0
        while self._older and os_ - self._older[0][0] >= lim:
            d0, f0 = self._older.popleft()
            os_, of = os_ - d0, of - d0 * f0
        self._sums = [rs, rf, os_, of]

    @property
    def speed_sd(self) -> float:
        return float(np.sqrt(self.P[0, 0]))

    def step(self, dt: float, a_fwd_prev: float, stationary: bool, a_lat: float, yaw_rate: float):
        """Predict over ``dt`` with the previous forward specific force, then apply the
        zero-velocity update or the non-holonomic speed; returns (speed, its sd)."""
        # a mounting yaw off by e reads e * a_lat of the lateral force as forward: where the
        # lateral force is large (turns) the speed's prediction is that much less certain,
        # one-signed over the turn (a_lat as the turn speed reads it: the level force of a
        # vehicle that leans)
        q_v = self.accel_noise ** 2 * dt + (self.YAW_SD_GAIN * self.yaw_sd * a_lat) ** 2 * dt * self.TURN_CORR_S
        self._predict(dt, a_fwd_prev * dt, q_v, self.bias_walk ** 2 * dt)
        v = float(self.x[0])
        gate = max(self.ZUPT_GATE_MPS, min(self.ZUPT_GATE_SIGMA * np.sqrt(self.P[0, 0]), self.ZUPT_GATE_MAX_MPS))
        self._push_force(dt, a_fwd_prev)
        rs, rf, os_, of = self._sums
        steady = os_ < 0.5 * self.STILL_ACCEL_S or \
            abs(rf / max(rs, 1e-9) - of / max(os_, 1e-9)) <= self.STILL_ACCEL_MPS2
        self._still_s = self._still_s + dt if stationary else 0.0
        if not self._moved:
            self._u += (a_fwd_prev - float(self.x[1])) * dt
            self._moved = abs(self._u) > self.STOP_CONFIRM_MOVE_MPS
        # (after a zero-velocity update the sigma is centimetres: a stop goes on being believed)
        believed = (not self._moved or self.P[0, 0] <= self.CONFIRM_ABOVE_SD_MPS ** 2
                    or self._still_s >= self.STOP_CONFIRM_S - 0.5 * dt)
        self.zupt = bool(stationary and steady and v <= gate and believed)
        if self.zupt:
            self._correct_speed(0.0, self._R_z[0, 0])
        elif abs(yaw_rate) > self.nhc_min_turn_rate and abs(a_lat) >= self.NHC_MIN_LAT_MPS2:
            v_meas = a_lat / yaw_rate
            if v_meas > 0:
                # the variance follows the predicted speed: weighting by the noisy
                # measurement itself would favour low readings and bias speed down
                # and it is inflated by the samples per NHC_CORR_S: successive readings share
                # their error (lateral bias, mounting, the turn's own dynamics), and taken as
                # independent at 20 Hz they made the filter sure of a wrong speed
                r = ((self.nhc_sd_rel * max(v, 1.0)) ** 2 + 0.5 ** 2) * max(1.0, self.NHC_CORR_S / dt)
                self._correct_speed(v_meas, r)
        if self.x[0] < 0:
            self.x = self.x.copy()
            self.x[0] = 0.0
        return self.speed, self.speed_sd

    def _predict(self, dt: float, du: float, q_v: float, q_b: float) -> None:
        """``v <- v - b dt + du``, the bias a random walk: process noise ``q_v`` and ``q_b``."""
        if self.x.size == 2:
            # the two-state filter in plain floats (it runs at every decimated sample): the
            # same products as :func:`strapdown.kalman.predict`'s F P F' + Q
            (v, b), ((p00, p01), (p10, p11)) = self.x, self.P
            a00, a01 = p00 - dt * p10, p01 - dt * p11      # F P
            self.x = np.array([v - dt * b + du, b])
            self.P = np.array([[a00 - dt * a01 + q_v, a01], [p10 - dt * p11, p11 + q_b]])
            return
        n = self.x.size
        F = np.eye(n)
        F[0, 1] = -dt
        Q = np.zeros((n, n))
        Q[0, 0], Q[1, 1] = q_v, q_b
        u = np.zeros(n)
        u[0] = du
        self.x, self.P = predict(self.x, self.P, F, Q, u=u)

    def _correct_speed(self, z: float, r: float) -> None:
        """A reading ``z`` of the speed with variance ``r`` (the Joseph form, as
        :func:`strapdown.kalman.correct`)."""
        if self.x.size == 2:
            (v, b), ((p00, p01), (p10, p11)) = self.x, self.P
            k0, k1 = p00 / (p00 + r), p10 / (p00 + r)
            y = z - v
            # (I - K H) P (I - K H)' + K r K' with H = (1, 0)
            a00, a01, a10, a11 = (1.0 - k0) * p00, (1.0 - k0) * p01, p10 - k1 * p00, p11 - k1 * p01
            self.x = np.array([v + k0 * y, b + k1 * y])
            self.P = np.array([[a00 * (1.0 - k0) + k0 * r * k0, -a00 * k1 + a01 + k0 * r * k1],
                               [a10 * (1.0 - k0) + k1 * r * k0, -a10 * k1 + a11 + k1 * r * k1]])
            return
        self.x, self.P, _, _ = correct(self.x, self.P, [z], self._H_v, np.array([[r]]))


#: the causal low-pass (Butterworth, order 2) of the lateral specific force and the yaw rate
#: before their ratio is taken as the speed in a turn, Hz. A turn lasts seconds; the body's
#: roll and bounce (1-2 Hz) put gravity and vibration into the lateral force, and their ratio
#: turns that noise into a biased speed. Swept with the 16 simulated ``car-quick`` drives and
#: the five real Győr exports (final distance error, mean |%| simulated; real, each): the
#: low-pass before decimation alone (8 Hz) 11.5 %; 2.0 / 22.5 / -7.8 / 11.5 / -0.4 %; 3 Hz
#: 9.2 %; 1.9 / 19.3 / -9.8 / 6.4 / -0.6 %; 0.8 Hz 6.3 %; -2.4 / 18.4 / -9.0 / 7.0 / -2.6 %;
#: 0.5 Hz 5.0 %; -0.9 / 7.8 / -9.5 / 5.9 / -5.1 %; 0.3 Hz 4.0 %; -0.5 / -18.2 / -12.0 / -4.9 /
#: -9.0 %. The real exports were the check as well as the choice: five recordings.
NHC_LOWPASS_HZ = 0.5


def _nhc_sos(fs: float):
    return signal.butter(2, min(NHC_LOWPASS_HZ, 0.45 * fs), fs=fs, output="sos")


class AlongRouteResult(NamedTuple):
    time_s: np.ndarray      #: shape (n,), s
    speed_mps: np.ndarray   #: shape (n,), forward speed, m/s
    distance_m: np.ndarray  #: shape (n,), distance travelled since the start, m
    speed_sd_mps: np.ndarray  #: shape (n,), the filter's 1-sigma speed uncertainty, m/s
    stationary: np.ndarray  #: shape (n,), bool: the zero-velocity updates the filter applied
    mounting: MountingEstimate  #: the mounting at the start
    detected: np.ndarray    #: shape (n,), bool: what the stillness detector said
    remounts_s: np.ndarray = np.zeros(0)   #: when the phone moved in its holder, s
    mountings: tuple = ()   #: the mounting from the start and from each remount
    wheelbase: tuple | None = None   #: the axle echo's wheelbase at the end, (mean, sd) m, if read
    n_echo: int = 0         #: axle-echo readings applied


def along_route_dead_reckoning(time_s, accel_b, gyro_b, *, mounting: MountingEstimate | None = None,
                               stationary=None, accel_noise: float = 0.3,
                               bias_walk: float = 2e-3, zupt_sd: float = 0.02,
                               nhc_min_turn_rate: float = 0.12, nhc_sd_rel: float = 0.25,
                               decimate_hz: float = 20.0, initial_speed_sd: float | None = None,
                               stillness: StillnessModel | None = None,
                               wheelbase_prior: tuple | None = None) -> AlongRouteResult:
    """Speed and distance along the track from the forward specific force.

    A two-state Kalman filter (speed, forward-accelerometer bias) runs forward in time:

    - predict with the forward specific force in the vehicle frame (gravity removed);
    - zero-velocity update when the vehicle stands (:func:`detect_stationary`, with the
      thresholds of ``stillness`` or of :func:`calibrate_stillness` on this drive) and
      standing is plausible (:class:`SpeedFilter`), which also pins the bias (a road grade
      at the stop, too);
    - in turns (``|yaw rate| > nhc_min_turn_rate`` and a lateral force of at least
      ``SpeedFilter.NHC_MIN_LAT_MPS2``), the non-holonomic constraint gives a speed
      measurement ``a_lat / yaw_rate`` with relative uncertainty ``nhc_sd_rel``, both
      low-passed at :data:`NHC_LOWPASS_HZ` first;
    - speed is kept non-negative: the vehicle drives forward along the route.

    Inputs are on one uniform clock (shape (n,), (n, 3), (n, 3)); the filter runs at
    ``decimate_hz`` on low-passed signals and its output is interpolated back.

    Without ``mounting``, the drive is split where P finds that the phone moved in its holder
    (:func:`detect_remounts`) and each stretch gets its own mounting (``mountings``,
    ``remounts_s``); a given ``mounting`` holds for the whole drive.

    Parameters
    ----------
    accel_noise : float
        Random-walk intensity of speed from unmodelled forward acceleration, m/s²/√Hz.
    bias_walk : float
        Random-walk intensity of the accelerometer bias (road grade), m/s²/√s.
    initial_speed_sd : float or None
        Uncertainty of the initial speed (taken as 0), m/s. None: 0.1 when the vehicle
        stands within the first 3 s, else 15 (a recording started while driving: the first turn, not a
        made-up accelerometer bias, must then supply the speed).
    wheelbase_prior : (float, float) or None
        Mean and sd of the vehicle's wheelbase, m (a car: :data:`strapdown.axle_echo.CAR_WHEELBASE_M`).
        Given, the filter also reads the axle echo (:mod:`strapdown.axle_echo`: the rear
        wheels meet the bumps the front ones met, wheelbase / speed later) at input rates of
        :data:`strapdown.axle_echo.MIN_RATE_HZ` and above, and carries the wheelbase as a
        third state; the result's ``wheelbase`` is its final (mean, sd). None: not read.
    """
    t = np.asarray(time_s, float)
    accel_b = np.asarray(accel_b, float)
    gyro_b = np.asarray(gyro_b, float)
    fs = _rate(t)
    if stationary is None:
        if stillness is None:
            stillness = calibrate_stillness(t, accel_b, gyro_b)
        stationary = detect_stationary(t, accel_b, gyro_b, model=stillness)
    stationary = np.asarray(stationary, bool)
    if mounting is None:
        # a phone that moved in its holder gets a mounting for each stretch between moves
        remounts = detect_remounts(t, accel_b, gyro_b)
        edges = np.concatenate([[0], np.searchsorted(t, remounts), [t.size]]).astype(int)
        mountings = _piece_mountings(t, accel_b, gyro_b, edges)
        unknown = np.zeros(t.size, bool)
        for m, i0, i1 in zip(mountings, edges[:-1], edges[1:]):
            unknown[i0:i1] = m.method == "unknown"
    else:
        remounts, mountings, edges = np.zeros(0), [mounting], np.array([0, t.size])
        unknown = np.full(t.size, mounting.method == "unknown")
    a_v, w_v = np.empty_like(accel_b), np.empty_like(gyro_b)
    for m, i0, i1 in zip(mountings, edges[:-1], edges[1:]):
        a_v[i0:i1] = accel_b[i0:i1] @ m.mat_vb.T
        w_v[i0:i1] = gyro_b[i0:i1] @ m.mat_vb.T
        a_v[i0:i1, 2] -= np.linalg.norm(m.gravity_b)
    kw = dict(accel_noise=accel_noise, bias_walk=bias_walk, zupt_sd=zupt_sd, nhc_min_turn_rate=nhc_min_turn_rate,
              nhc_sd_rel=nhc_sd_rel, decimate_hz=decimate_hz, initial_speed_sd=initial_speed_sd,
              wheelbase_prior=wheelbase_prior)
    res = _along_route(t, a_v, w_v, fs, mountings[0], stationary, pieces=list(zip(edges[:-1].tolist(), mountings)),
                       **kw)
    # where the forward axis is known without its sign the speed is v0 + or - the integrated
    # forward acceleration, and with no stop and no turn neither v0 nor the sign shows in
    # the data. The guess is returned, with a sigma that says it is one
    sd = np.where(unknown, np.maximum(res.speed_sd_mps, UNKNOWN_SPEED_SD), res.speed_sd_mps)
    return res._replace(speed_sd_mps=sd, remounts_s=remounts, mountings=tuple(mountings))


def detect_remounts(time_s, accel_b, gyro_b, config=None) -> np.ndarray:
    """When the phone moved in its holder, s: the remounts that P's gravity estimate finds
    (:attr:`strapdown.Preprocessed.remounts_s`; a recording too short or too slow for P has
    none)."""
    try:
        return preprocess_uniform(time_s, accel_b, gyro_b, config).remounts_s
    except ValueError:
        return np.zeros(0)


def _piece_mountings(t, accel_b, gyro_b, edges) -> list:
    """The mounting of each stretch between remounts. A stretch that does not tell its yaw
    (too short, no straights) takes the yaw of the nearest one that does, with its own
    levelling, as 'unknown' (its speed sd is then ``UNKNOWN_SPEED_SD``); when none does, the
    error of the whole drive's estimate is raised."""
    out: list = []
    for i0, i1 in zip(edges[:-1], edges[1:]):
        try:
            out.append(estimate_mounting_yaw(t[i0:i1], accel_b[i0:i1], gyro_b[i0:i1]))
        except ValueError:
            out.append(None)
    known = [k for k, m in enumerate(out) if m is not None]
    whole = None
    if not known:
        # no stretch tells: the whole drive's yaw (it raises when the drive cannot tell either)
        # for every stretch, as 'unknown', since it mixes the attitudes across the moves
        whole = estimate_mounting_yaw(t, accel_b, gyro_b)
    for k, m in enumerate(out):
        if m is None:
            i0, i1 = edges[k], edges[k + 1]
            ref = whole if whole is not None else out[min(known, key=lambda j: abs(j - k))]
            g_b = estimate_gravity(accel_b[i0:i1], gyro_b[i0:i1], rate_hz=_rate(t[i0:i1]), mean_of="straights") \
                if i1 - i0 > 1 else ref.gravity_b
            out[k] = MountingEstimate(g_b, level_rotation(g_b), ref.yaw_rad, "unknown", 0, YAW_SD_MAX)
    return out


def _along_route(t, a_v, w_v, fs, mounting, stationary, *, accel_noise, bias_walk, zupt_sd,
                 nhc_min_turn_rate, nhc_sd_rel, decimate_hz, initial_speed_sd,
                 wheelbase_prior=None, pieces=None) -> AlongRouteResult:
    """The filter on vehicle-frame signals (gravity removed from z). ``pieces``: (first
    sample, mounting) of each stretch between remounts (None: ``mounting`` throughout); each
    gets its own lean tracker and its own yaw sd, as the streaming front end's restart does.
    The accelerometer bias runs on across a remount: making it as uncertain as at the start
    there was tried on six simulated remounts and was better on two, worse on three (final
    distance errors with / without: 30 / 46, 125 / 119, 1344 / 1994, 115 / 44, 350 / 59 %, one
    not found)."""
    if pieces is None:
        pieces = [(0, mounting)]
    # causal low-pass before decimation: the filter is a forward (real-time) estimator
    sos = signal.butter(2, min(0.4 * decimate_hz, 0.45 * fs), fs=fs, output="sos")
    a_f = signal.sosfilt(sos, a_v, axis=0)
    # the turn's lateral force and yaw rate for the non-holonomic speed, low-passed further
    # (the lateral force of a vehicle that leans into its turns taken in the level frame)
    a_lat = np.empty(t.size)
    ends = [p[0] for p in pieces[1:]] + [t.size]
    for (i0, m), i1 in zip(pieces, ends):
        a_lat[i0:i1] = LeanCompensator(fs, float(np.linalg.norm(m.gravity_b))).push(a_v[i0:i1, 1], w_v[i0:i1])
    nhc = signal.sosfilt(_nhc_sos(fs), np.column_stack([a_lat, w_v[:, 2]]), axis=0)
    step = max(1, int(round(fs / decimate_hz)))
    idx = np.arange(0, t.size, step)
    td = t[idx]
    af, alat, wz = a_f[idx, 0], nhc[idx, 0], nhc[idx, 1]
    st = stationary[idx]
    n = td.size
    v = np.zeros(n)
    sd = np.zeros(n)
    if initial_speed_sd is None:
        # standing within the first 3 s (a whole window and the detector's run rule erode the start)
        initial_speed_sd = 0.1 if st[: max(1, int(3.0 * fs / step))].any() else 15.0
    kf = SpeedFilter(initial_speed_sd=initial_speed_sd, accel_noise=accel_noise, bias_walk=bias_walk,
                     zupt_sd=zupt_sd, nhc_min_turn_rate=nhc_min_turn_rate, nhc_sd_rel=nhc_sd_rel,
                     wheelbase_prior=wheelbase_prior, yaw_sd=mounting.yaw_sd_rad)
    echoes = {}
    if wheelbase_prior is not None:
        from .axle_echo import AxleEcho

        echoes = dict(AxleEcho(fs, step).push(a_v[:, 2]))
    v[0], sd[0] = kf.speed, kf.speed_sd
    applied = np.zeros(n, bool)
    n_echo = 0
    piece_of = np.searchsorted([p[0] for p in pieces], idx, side="right") - 1
    for k in range(1, n):
        if piece_of[k] != piece_of[k - 1]:
            kf.yaw_sd = pieces[piece_of[k]][1].yaw_sd_rad
        v[k], sd[k] = kf.step(td[k] - td[k - 1], af[k - 1], bool(st[k]), alat[k], wz[k])
        applied[k] = kf.zupt
        ac = echoes.get(int(idx[k]))
        if ac is not None and kf.echo_update(ac, fs):
            v[k], sd[k] = kf.speed, kf.speed_sd
            n_echo += 1
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(td))])
    speed = np.interp(t, td, v)
    nearest = np.minimum(np.arange(t.size) // step + ((np.arange(t.size) % step) * 2 >= step), n - 1)
    return AlongRouteResult(t, speed, np.interp(t, td, dist), np.interp(t, td, sd), applied[nearest],
                            mounting, stationary, wheelbase=kf.wheelbase, n_echo=n_echo)
