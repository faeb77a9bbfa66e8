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

from typing import NamedTuple

import numpy as np
from scipy import signal
from scipy.spatial.transform import Rotation

from .lean import LeanCompensator
from .mechanization import Trajectory, mechanize
from .preprocess import estimate_gravity, preprocess_uniform
from .rotations import level_rotation
from .saturation import forward_share, saturated_samples
from .speed_filter import UNKNOWN_SPEED_SD, SpeedFilter
from .stationary import StillnessModel, calibrate_stillness, detect_stationary, still_windows

__all__ = ["MountingEstimate", "estimate_mounting_yaw", "detect_remounts", "free_inertial",
           "level_frame_dead_reckoning", "LevelFrameResult",
           "AlongRouteResult", "along_route_dead_reckoning"]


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
    remounts_s: np.ndarray = np.zeros(0)   #: when the phone moved in its holder, s (the move began after)
    settled_s: np.ndarray = np.zeros(0)    #: ... and when it surely lay in its new attitude, s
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
    - the speed reported is kept non-negative: the vehicle drives forward along the route
      (the filter's state may go below zero once a reading has set the speed's level: that
      drift is what the next reading teaches the bias; see :meth:`SpeedFilter.step`);
    - where the accelerometer clipped at its full scale (:mod:`strapdown.saturation`) the
      forward force is not known, and the speed's prediction is that much less certain.

    Inputs are on one uniform clock (shape (n,), (n, 3), (n, 3)); the filter runs at
    ``decimate_hz`` on low-passed signals and its output is interpolated back.

    Without ``mounting``, the drive is split where P finds that the phone moved in its holder
    (:attr:`strapdown.Preprocessed.remounts_s`) and each stretch gets its own mounting
    (``mountings``, ``remounts_s``), estimated from where the phone surely lay in that attitude
    (``settled_s``); between the two times the speed's sd is ``UNKNOWN_SPEED_SD``. A given
    ``mounting`` holds for the whole drive.

    Parameters
    ----------
    stationary : ndarray of bool, shape (n,), optional
        Where the vehicle stands (zero-velocity updates where the filter finds standing
        plausible). None: :func:`detect_stationary` with ``stillness``.
    stillness : StillnessModel or None
        The stationary detector's thresholds; None: :func:`calibrate_stillness` on this drive.
        With ``wheelbase_prior`` its test also tells the axle echo where the vehicle may have
        stood (:meth:`strapdown.speed_filter.SpeedFilter.echo_update`'s ``quiet``), besides
        ``stationary``.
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
    # where the still test passed, before its run-length rule (the axle echo's broad search is
    # not made there: SpeedFilter.echo_update), and where flags given say the vehicle stood
    quiet = stationary
    if wheelbase_prior is not None:
        model = calibrate_stillness(t, accel_b, gyro_b) if stillness is None else stillness
        quiet = stationary | still_windows(accel_b, gyro_b, fs, model)
    if mounting is None:
        # a phone that moved in its holder gets a mounting for each stretch between moves
        remounts, settled = _remount_times(t, accel_b, gyro_b)
        edges = np.concatenate([[0], np.searchsorted(t, remounts), [t.size]]).astype(int)
        # each stretch's mounting from where the phone surely lay in that attitude
        starts = np.concatenate([[0], np.searchsorted(t, settled)]).astype(int)
        starts = np.clip(starts, edges[:-1], np.maximum(edges[1:] - 1, edges[:-1]))
        mountings = _piece_mountings(t, accel_b, gyro_b, edges, starts)
        unknown = np.zeros(t.size, bool)
        for m, i0, i1 in zip(mountings, edges[:-1], edges[1:]):
            unknown[i0:i1] = m.method == "unknown"
        for i0, i1 in zip(edges[1:-1], starts[1:]):
            unknown[i0:i1] = True      # the move happened in there: its attitude is not known
    else:
        remounts = settled = np.zeros(0)
        mountings, edges = [mounting], np.array([0, t.size])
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
                       quiet=quiet, saturated=_forward_saturation(accel_b, mountings, edges), **kw)
    # where the forward axis is known without its sign the speed is v0 + or - the integrated
    # forward acceleration, and with no stop and no turn neither v0 nor the sign shows in
    # the data. The guess is returned, with a sigma that says it is one
    sd = np.where(unknown, np.maximum(res.speed_sd_mps, UNKNOWN_SPEED_SD), res.speed_sd_mps)
    return res._replace(speed_sd_mps=sd, remounts_s=remounts, settled_s=settled, mountings=tuple(mountings))


def detect_remounts(time_s, accel_b, gyro_b, config=None) -> np.ndarray:
    """When the phone moved in its holder, s: the remounts that P's gravity estimate finds
    (:attr:`strapdown.Preprocessed.remounts_s`; a recording too short or too slow for P has
    none)."""
    return _remount_times(time_s, accel_b, gyro_b, config)[0]


def _remount_times(time_s, accel_b, gyro_b, config=None) -> tuple[np.ndarray, np.ndarray]:
    """P's ``remounts_s`` and ``settled_s`` (both empty for a recording too short or too slow
    for P)."""
    try:
        pre = preprocess_uniform(time_s, accel_b, gyro_b, config)
    except ValueError:
        return np.zeros(0), np.zeros(0)
    return pre.remounts_s, pre.settled_s


def _piece_mountings(t, accel_b, gyro_b, edges, starts=None) -> list:
    """The mounting of each stretch between remounts, estimated from its samples from
    ``starts`` (its first sample where None). A stretch that does not tell its yaw
    (too short, no straights) takes the yaw of the nearest one that does, with its own
    levelling, as 'unknown' (its speed sd is then ``UNKNOWN_SPEED_SD``); when none does, the
    error of the whole drive's estimate is raised."""
    out: list = []
    for i0, i1 in zip(edges[:-1] if starts is None else starts, edges[1:]):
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
            i0, i1 = (edges[k] if starts is None else starts[k]), edges[k + 1]
            ref = whole if whole is not None else out[min(known, key=lambda j: abs(j - k))]
            g_b = estimate_gravity(accel_b[i0:i1], gyro_b[i0:i1], rate_hz=_rate(t[i0:i1]), mean_of="straights") \
                if i1 - i0 > 1 else ref.gravity_b
            out[k] = MountingEstimate(g_b, level_rotation(g_b), ref.yaw_rad, "unknown", 0, YAW_SD_MAX)
    return out


def _forward_saturation(accel_b, mountings, edges) -> np.ndarray:
    """Each sample's clipped axes, weighted by their part of the forward axis of the
    mounting of its stretch (:func:`strapdown.saturation.forward_share`)."""
    sat = saturated_samples(accel_b)
    out = np.zeros(sat.shape[0])
    for m, i0, i1 in zip(mountings, edges[:-1], edges[1:]):
        out[i0:i1] = forward_share(sat[i0:i1], m.mat_vb)
    return out


def _along_route(t, a_v, w_v, fs, mounting, stationary, *, accel_noise, bias_walk, zupt_sd,
                 nhc_min_turn_rate, nhc_sd_rel, decimate_hz, initial_speed_sd,
                 wheelbase_prior=None, pieces=None, quiet=None, saturated=None) -> AlongRouteResult:
    """The filter on vehicle-frame signals (gravity removed from z). ``pieces``: (first
    sample, mounting) of each stretch between remounts (None: ``mounting`` throughout); each
    gets its own lean tracker and its own yaw sd, as the streaming front end's restart does.
    The accelerometer bias runs on across a remount: making it as uncertain as at the start
    there was tried on six simulated remounts and was better on two, worse on three (final
    distance errors with / without: 30 / 46, 125 / 119, 1344 / 1994, 115 / 44, 350 / 59 %, one
    not found). ``saturated``: per sample, the clipped axes weighted by their part of the
    forward axis (:func:`_forward_saturation`; None: no clipping)."""
    if pieces is None:
        pieces = [(0, mounting)]
    # causal low-pass before decimation: the filter is a forward (real-time) estimator
    sos = signal.butter(2, min(0.4 * decimate_hz, 0.45 * fs), fs=fs, output="sos")
    a_f = signal.sosfilt(sos, a_v, axis=0)
    # the share of samples at the accelerometer's full scale, through the same low-pass
    sat_f = np.maximum(signal.sosfilt(sos, np.asarray(saturated, float)), 0.0) if saturated is not None \
        else np.zeros(t.size)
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
    af, alat, wz, sat = a_f[idx, 0], nhc[idx, 0], nhc[idx, 1], sat_f[idx]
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
    echoes, quiet_n = {}, None
    if wheelbase_prior is not None:
        from .axle_echo import AxleEcho

        echo = AxleEcho(fs, step)
        echoes = dict(echo.push(a_v[:, 2]))
        # how many centres passed the still test up to each sample (for each reading's window)
        q = stationary if quiet is None else np.asarray(quiet, bool)
        quiet_n, win = np.concatenate([[0], np.cumsum(q)]), echo.window
    v[0], sd[0] = kf.speed, kf.speed_sd
    known = np.zeros(n, bool)       # a reading has set the speed's level (SpeedFilter.level_known)
    known[0] = kf.level_known
    applied = np.zeros(n, bool)
    n_echo = 0
    piece_of = np.searchsorted([p[0] for p in pieces], idx, side="right") - 1
    for k in range(1, n):
        if piece_of[k] != piece_of[k - 1]:
            kf.yaw_sd = pieces[piece_of[k]][1].yaw_sd_rad
        v[k], sd[k] = kf.step(td[k] - td[k - 1], af[k - 1], bool(st[k]), alat[k], wz[k], sat[k - 1])
        applied[k] = kf.zupt
        ac = echoes.get(int(idx[k]))
        if ac is not None and kf.echo_update(
                ac, fs, quiet=bool(quiet_n[idx[k] + 1] > quiet_n[max(idx[k] - win + 1, 0)])):
            v[k], sd[k] = kf.speed, kf.speed_sd
            n_echo += 1
        known[k] = kf.level_known
    sd = np.where(known, sd, np.maximum(sd, UNKNOWN_SPEED_SD))
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(td))])
    speed = np.interp(t, td, v)
    nearest = np.minimum(np.arange(t.size) // step + ((np.arange(t.size) % step) * 2 >= step), n - 1)
    return AlongRouteResult(t, speed, np.interp(t, td, dist), np.interp(t, td, sd), applied[nearest],
                            mounting, stationary, wheelbase=kf.wheelbase, n_echo=n_echo)
