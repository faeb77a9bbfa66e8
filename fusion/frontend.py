"""The streaming front end: IMU samples in, one window's evidence out.

One path for a whole drive and for live chunks (ARCHITECTURE.md): the streaming
preprocessing P (:class:`strapdown.StreamingPreprocessor`) and the segmentor give each 2 s
window's segment probabilities; the streaming along-route dead reckoning
(:class:`strapdown.StreamingAlongRouteDR`, at the phone's rate with its causal anti-alias
low-pass before it decimates) gives the speed over the filters' step (from the last window's
centre to this one's). :meth:`RoutePositioner.locate`
replays a recording through it in one push; :class:`fusion.OnlineLocator` pushes chunks as
they arrive. Any chunking gives the same evidence (one exception, a phone moved in its holder
just before the mounting's warm-up ends: see :class:`SpeedTrack`).

The mounting rule is the same on both paths (and the stationary detector's thresholds go
with it): estimated from exactly the first ``warmup_s`` of samples (retried every 10 s until it
succeeds and, for ``UNKNOWN_SIGN_AFTER_WARMUPS`` warm-ups, until a turn or a start shows the
forward sign), or given. A warmed-up mounting's yaw is then estimated again every ``REFINE_S``
from all the samples since it began, up to ``REFINE_UNTIL_S`` (the levelling stays). A batch run may
instead estimate it from the whole drive first and pass it in (an explicit option of
``locate``).

A forward sign taken from starts alone is checked against the turns as they come
(``SIGN_CHECK_S``): where they disagree, the dead reckoning starts again with the turns' sign.

When P finds that the phone moved in its holder, it says when the move may have begun (the
end of the last block in the old attitude, :attr:`strapdown.Preprocessed.remounts_s`) and when
the phone surely lay in its new one (the end of the first block in it,
:attr:`strapdown.Preprocessed.settled_s`). The dead reckoning from the first time on is dropped
and started again from the second, with a mounting warmed up on the samples from there on (kept
for ``KEEP_RAW_S``): a warm-up that took in samples of the old attitude mixed two gravities (3 s
of a 20 s warm-up, with the phone turned by 25°, gave a yaw 74° off). The windows in between
have no dead-reckoned speed (their speed is unknown to the filters). A given mounting is then
estimated again too. Windows still waiting for their speed get the new one. Live, the windows between
the move and its discovery (10 s or more later) have already gone out with the old speed;
replaying the whole drive at once, none has.
"""
from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np

import strapdown as sd
from strapdown.preprocess import check_imu_chunk
from strapdown.speed_filter import UNKNOWN_SPEED_SD

from .vibration_map import window_envelopes

__all__ = ["WindowEvidence", "StreamingFrontEnd", "SpeedTrack", "window_means", "front_end_speed"]


class WindowEvidence(NamedTuple):
    """What the filters consume for one window."""

    time_s: float          #: centre of the window, s
    t_start_s: float
    t_end_s: float
    proba: np.ndarray      #: shape (n_segments,), segmentor probabilities over all segments
    speed_mps: float       #: dead-reckoned speed averaged over the step, from the last window's centre to this one's, m/s
    speed_sd_mps: float    #: its 1-sigma, m/s (30 or more: unknown; no mounting sign, or no reading of its level, yet)
    envelope: np.ndarray | None = None  #: shape (blocks,), the window's vertical vibration envelope


def window_means(t, x, t0, t1) -> np.ndarray:
    """Mean of ``x`` over samples with ``t0 <= t < t1``, per window (0 where a window is empty)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    lo, hi = np.searchsorted(t, t0, side="left"), np.searchsorted(t, t1, side="left")
    n = hi - lo
    return np.where(n > 0, (c[hi] - c[lo]) / np.maximum(n, 1), 0.0)


#: raw samples kept for a dead reckoning started again after a remount, s (P finds a remount
#: at most 2 x ``strapdown.preprocess.REMOUNT_WITHIN_S`` after the move)
KEEP_RAW_S = 300.0

#: the share of a window without dead-reckoned speed beyond which its speed's sd grows by that
#: share of :data:`strapdown.speed_filter.UNKNOWN_SPEED_SD` (a remount's gap in it)
UNCOVERED_TOL = 0.1

#: a dead reckoning started again after a remount may start at rest where the last speed
#: before the move was a stop and the phone settled within this time of it, s
REST_HINT_GAP_S = 4.0

#: a forward sign that no turn or start has shown is accepted after this many warm-ups (the
#: speed's sd is then 30 m/s: the dead reckoning says it does not know its sign)
UNKNOWN_SIGN_AFTER_WARMUPS = 2.0

#: the mounting methods whose forward sign a turn regression gave (the others' sign is
#: checked again, below)
TURN_SIGNED = ("straights+turns", "turns")

#: a mounting whose forward sign came from starts or weak turns (or was unknown) is checked again
#: every ``SIGN_CHECK_S`` on the last ``SIGN_CHECK_WINDOW_S`` of samples, until a turn shows
#: the sign; if the turns disagree (the start-based sign was wrong), the dead reckoning is
#: started again there with the turns' mounting (an unknown sign is replaced by the first that
#: a start or a gentle turn shows, and checked on). A start-based sign can be wrong (a drive that
#: sets off while rolling back, a brake-and-go in traffic); a wrong sign makes the speed grow
#: without bound while the filter believes its sigma, and the filter then follows it off the
#: route (simulated car drive d048, SIM_VERSION 7: a mean error of 422 m with a dead reckoning
#: that, mounted from the whole drive, is 12 m)
SIGN_CHECK_S = 10.0
SIGN_CHECK_WINDOW_S = 120.0

#: a mounting with a known forward sign is estimated again every ``REFINE_S`` from all the
#: samples since it began, until they span ``REFINE_UNTIL_S``; the dead reckoning then goes on
#: with the new one (same sign: its speed carries over). The first minute is a short base for
#: the yaw: on the real export rsq_q3-01 the first 70 s give 124.5° where the whole drive gives
#: 105.8° (a 108 s drive: the first refinement comes too late to help it). On the five real
#: Győr exports the front end's speed RMS error against GNSS went 3.6 / 2.3 / 9.5 / 6.7 / 2.2 ->
#: 3.1 / 1.5 / 9.6 / 6.7 / 2.2 m/s (python -m fusion.benchmark real-dr); 16 simulated car-quick
#: drives and the car test drives moved by at most 0.03 m/s on average
REFINE_S = 30.0
REFINE_UNTIL_S = 240.0

#: The warm-up levels with the gravity of its straights (:func:`strapdown.estimate_mounting_yaw`),
#: where a drive that set off from rest was accelerating on average: that mean acceleration
#: lies in the gravity, and the dead reckoning reads its negative as a forward bias, which the
#: filter learns only at the next stop, turn or axle echo. On 16 simulated car-quick drives the
#: straights' gravity lay 0.16-0.59 m/s² forward of the stops' in their first 60 s, and the
#: speed of the first 40 s was 0.66-0.99 of the truth (0.99-1.14 after). So the warm-up's
#: samples first go once through a dead reckoning of their own; where it began at rest (its
#: first zero-velocity update before the vehicle had moved) and has learned the bias to
#: ``WARMUP_BIAS_MAX_SD`` (half its prior sd), that bias is the prior mean of the dead
#: reckoning that runs (its prior sd stays :attr:`strapdown.speed_filter.SpeedFilter.INITIAL_BIAS_SD`:
#: the warm-up's samples then weigh the bias's mean twice, but not its certainty). Not where the
#: mounting is given (``SpeedTrack(mounting=...)``: no warm-up), nor after a wrong sign's restart
#: (the vehicle is moving there). The windows of the warm-up wait for
#: the mounting anyway, so nothing is later than it was. Measured: the first 40 s at 1.00-1.04
#: of the truth on the 13 of those drives that the rule lets in (the other 3 had not been seen
#: at rest before moving); `python -m fusion.pipeline --scenario car-quick`: along-route dead
#: reckoning 39.5 -> 24.4 m, ours 9.5 -> 6.7 m, the test drives' speed RMS error 1.28 -> 0.70
#: m/s. Without the rest rule the five real Győr exports (which start moving) had their
#: front end's speed RMS error with the axle echo 2.0 / 1.1 / 2.4 / 1.1 / 1.6 -> 2.0 / 1.1 / 2.6
#: / 1.1 / 1.9 m/s: there the bias a warm-up learns is its road's grade and turns, not a
#: start's acceleration; with it, the same to the digit (python -m fusion.benchmark real-dr)
WARMUP_BIAS_PASS = True
WARMUP_BIAS_MAX_SD = 0.15


def warmup_mounting(t0_s: float, rate_hz: float, accel_b, gyro_b, n_use: int, *, warmup_s: float,
                    final: bool = False):
    """The mounting rule of both paths: (mounting, stillness thresholds) from the first
    ``n_use`` samples, or None when they do not tell yet (no mounting, or a forward sign
    still unknown before ``UNKNOWN_SIGN_AFTER_WARMUPS`` warm-ups, unless ``final``)."""
    t = t0_s + np.arange(n_use) / rate_hz
    try:
        m = sd.estimate_mounting_yaw(t, accel_b[:n_use], gyro_b[:n_use])
    except ValueError:
        return None
    if m.method == "unknown" and not final and n_use < UNKNOWN_SIGN_AFTER_WARMUPS * warmup_s * rate_hz:
        return None
    return m, sd.calibrate_stillness(t, accel_b[:n_use], gyro_b[:n_use])


def front_end_speed(recording, warmup_s: float, preprocess: sd.PreprocessConfig | None = None,
                    wheelbase_prior: tuple | None = None) -> sd.SpeedSamples | None:
    """The front end's dead-reckoned speed of a whole recording, alone (no segmentor): the
    same mounting rule (:func:`warmup_mounting`, retried every 10 s), the same restarts where
    P finds that the phone moved in its holder, and the same streaming dead reckoning at the
    phone's rate (:class:`SpeedTrack`), with the P settings ``preprocess`` that find the
    remounts. None when no mounting can be found."""
    rate = recording.accel_rate_hz
    imu = recording.aligned(rate)
    t0 = float(imu.time_s[0])
    pre = sd.StreamingPreprocessor(rate, t0, preprocess).push(imu.accel_b, imu.gyro_b)
    track = SpeedTrack(rate, t0_s=t0, warmup_s=warmup_s, wheelbase_prior=wheelbase_prior)
    track.push(imu.accel_b, imu.gyro_b, pre.remounts_s, pre.settled_s)
    track.flush()
    if track.time_s.size == 0:
        return None
    return sd.SpeedSamples(track.time_s, track.speed_mps, track.speed_sd_mps, np.zeros(track.time_s.size, bool))


def _yaw_in_level_frame_of(ref: sd.MountingEstimate, m: sd.MountingEstimate) -> float:
    """The yaw of ``m``'s forward axis in ``ref``'s level frame, rad: each estimate's yaw is
    relative to its own level frame, and a phone between two of its axes can change which
    axis that frame starts from."""
    f = ref.mat_lb @ m.mat_vb[0]
    return float(np.arctan2(f[1], f[0]))


def _opposite(yaw_a: float, yaw_b: float) -> bool:
    """Whether two yaws (rad) point more than 90° apart: opposite forward signs."""
    return abs(np.angle(np.exp(1j * (yaw_a - yaw_b)))) > np.pi / 2


class SpeedTrack:
    """The front end's dead-reckoned speed as samples arrive: the mounting warm-up, the
    streaming dead reckoning, and its restart at each remount (see the module docstring).

    :attr:`time_s`, :attr:`speed_mps`, :attr:`speed_sd_mps` hold the speed samples made so
    far (the caller drops those it no longer needs with :meth:`keep_from`). Samples are kept
    by reference (:class:`StreamingFrontEnd` pushes copies).

    Chunking does not change the speeds, with one exception: P finds a remount some 10 s or
    more after the move, so a warm-up that ends in between has, pushed in chunks, already
    used samples from after the move (and keeps that mounting until the remount restarts the
    dead reckoning), while one push that holds the move stops the warm-up there. The same
    holds for two remounts less than ``warmup_s`` apart.
    """

    def __init__(self, rate_hz: float, *, t0_s: float = 0.0, mounting: sd.MountingEstimate | None = None,
                 stillness: sd.StillnessModel | None = None, warmup_s: float = 60.0,
                 wheelbase_prior: tuple | None = None):
        self.rate_hz, self.t0_s, self.warmup_s = float(rate_hz), float(t0_s), float(warmup_s)
        self.mounting, self.stillness = mounting, stillness
        self.wheelbase_prior = wheelbase_prior   # the axle echo's wheelbase (mean, sd), m, or None
        self._given_stillness = stillness is not None
        self._dr = None if mounting is None else sd.StreamingAlongRouteDR(rate_hz, mounting, t0_s=t0_s,
                                                                          stillness=stillness,
                                                                          wheelbase_prior=wheelbase_prior)
        self._buf_a, self._buf_w = [], []     # raw samples kept until the mounting is known
        self._buf_start = 0                   # index of the buffer's first sample
        self._hist = deque()                  # (first index, accel, gyro) of the last KEEP_RAW_S
        self._n = 0
        self._n_try = max(int(round(self.warmup_s * self.rate_hz)), 2)   # counted from _buf_start
        self.remounts_s: list[float] = []     #: the remounts so far
        self.settled_s: list[float] = []      #: where the dead reckoning began again after each
        self.sign_restarts_s: list[float] = []  #: where a wrong forward sign was put right
        self._check_at = None                 # sample index of the next check of the sign
        self._refine_at = None                # sample index of the next refinement of the mounting
        self._mount_from = 0                  # sample index where the mounting in use starts
        self._refine_from = 0                 # first sample of the refinement's base
        self.time_s, self.speed_mps, self.speed_sd_mps = np.zeros(0), np.zeros(0), np.zeros(0)
        # whether the next dead reckoning may start at rest (``SpeedFilter``'s wait for a stop
        # at an unknown speed): at the recording's start, or after a remount where the last
        # speed before it was a stop
        self._rest_hint = True

    def push(self, a, w, remounts_s=(), settled_s=None) -> None:
        """Add samples, and the remounts P found up to them (times, s, in order; with
        ``settled_s``, when the phone lay in its new attitude, each; None: at once)."""
        n0 = self._n
        self._hist.append((self._n, a, w))
        self._n += a.shape[0]
        keep_from = self._n - int(round(KEEP_RAW_S * self.rate_hz))
        if self._check_at is not None:      # the sign check needs its window, whatever the chunks
            keep_from = min(keep_from, self._check_at - int(round(SIGN_CHECK_WINDOW_S * self.rate_hz)))
        if self._refine_at is not None:     # and the refinement all samples since the mounting began
            keep_from = min(keep_from, self._refine_from)
        if self._dr is None:                # and the refinement of a mounting still warming up
            keep_from = min(keep_from, self._buf_start)
        while self._hist and self._hist[0][0] + self._hist[0][1].shape[0] <= keep_from:
            self._hist.popleft()
        idx = [self._index(r) for r in remounts_s]
        if settled_s is not None and len(settled_s) != len(idx):
            raise ValueError(f"settled_s must have one time per remount (got {len(settled_s)} for {len(idx)})")
        idx_s = idx if settled_s is None else [max(self._index(r), i) for r, i in zip(settled_s, idx)]
        if self._dr is None:
            self._buf_a.append(a)
            self._buf_w.append(w)
            self._warm_up(limit=idx[0] if idx else None)
        else:
            self._push_checked(a, w, n0)
        for k, r in enumerate(remounts_s):
            self._remount(float(r), idx[k], idx_s[k], idx[k + 1] if k + 1 < len(idx) else None)

    def flush(self) -> None:
        """The end of the recording: a last try for the mounting, and the last speeds."""
        if self._dr is None and self._buf_a:
            self._try_mounting(self._n - self._buf_start, final=True)
        if self._dr is not None:
            self._append(self._dr.flush())

    def keep_from(self, t_s: float) -> None:
        """Drop the speed samples before ``t_s``."""
        keep = self.time_s >= t_s
        self.time_s, self.speed_mps, self.speed_sd_mps = self.time_s[keep], self.speed_mps[keep], self.speed_sd_mps[keep]

    def _index(self, r_s: float) -> int:
        return int(np.ceil((r_s - self.t0_s) * self.rate_hz - 1e-9))

    def _warm_up(self, limit: int | None = None) -> None:
        # the mounting is estimated from exactly the first warmup_s (then +10 s, ...) of
        # samples, whatever the chunks, so that chunking does not change the result; never
        # from samples past the next remount (``limit``)
        n = self._n if limit is None else min(self._n, limit)
        while self._dr is None and n - self._buf_start >= self._n_try:
            self._try_mounting(self._n_try)

    def _remount(self, r_s: float, i_r: int, i_settled: int, i_next: int | None) -> None:
        """The phone moved in its holder after ``r_s`` (sample ``i_r``) and lay in its new
        attitude from sample ``i_settled``: drop the speeds from the first, start again from
        the second."""
        self.remounts_s.append(r_s)
        first = self._hist[0][0] if self._hist else self._n
        i_r = max(i_r, first, self._buf_start)
        i_settled = min(max(i_settled, i_r), self._n if i_next is None else min(i_next, self._n))
        if self._dr is None and self._buf_a and i_r - self._buf_start >= 2:
            # the samples before the move get their speed, from a mounting of those alone
            self._try_mounting(i_r - self._buf_start, final=True, n_push=i_r - self._buf_start)
        keep = self.time_s < r_s
        self.time_s, self.speed_mps, self.speed_sd_mps = self.time_s[keep], self.speed_mps[keep], self.speed_sd_mps[keep]
        # (the speed is unknown between the two times: a stop before them says little after a gap)
        self._rest_hint = bool(self.speed_mps.size and self.speed_mps[-1] < 0.5 and self.speed_sd_mps[-1] < 1.0
                               and (i_settled - i_r) <= REST_HINT_GAP_S * self.rate_hz)
        self.settled_s.append(self.t0_s + i_settled / self.rate_hz)
        a, w = self._raw(i_settled, self._n)
        self._buf_a, self._buf_w = ([a], [w]) if a.shape[0] else ([], [])
        self._buf_start = i_settled
        self._dr, self.mounting, self._check_at, self._refine_at = None, None, None, None
        if not self._given_stillness:
            self.stillness = None
        self._n_try = max(int(round(self.warmup_s * self.rate_hz)), 2)
        self._warm_up(limit=i_next)

    def _try_mounting(self, n_use: int, final: bool = False, n_push: int | None = None) -> None:
        a, w = np.concatenate(self._buf_a), np.concatenate(self._buf_w)
        self._buf_a, self._buf_w = [a], [w]
        t0 = self.t0_s + self._buf_start / self.rate_hz
        found = warmup_mounting(t0, self.rate_hz, a, w, n_use, warmup_s=self.warmup_s, final=final)
        if found is None:
            # no mounting yet, or its forward sign unknown (no turn, no start): try again
            # 10 s later; until then the windows wait
            self._n_try = n_use + int(round(10.0 * self.rate_hz))
            return
        self.mounting = found[0]
        if self.stillness is None:
            self.stillness = found[1]
        kw = dict(t0_s=t0, stillness=self.stillness, wheelbase_prior=self._wheelbase(), may_be_at_rest=self._rest_hint)
        bias = 0.0
        if WARMUP_BIAS_PASS:
            # the warm-up's samples once through a dead reckoning of their own: where it began
            # at rest, the bias it learned is the prior mean of the one that runs (WARMUP_BIAS_PASS)
            n_probe = n_use if n_push is None else n_push
            probe = sd.StreamingAlongRouteDR(self.rate_hz, self.mounting, **kw)
            probe.push(a[:n_probe], w[:n_probe])
            probe.flush()
            if probe.began_at_rest and probe.bias_sd <= WARMUP_BIAS_MAX_SD:
                bias = probe.bias
        self._dr = sd.StreamingAlongRouteDR(self.rate_hz, self.mounting, initial_bias=bias, **kw)
        self._buf_a, self._buf_w = [], []
        self._mount_from = self._refine_from = self._buf_start
        self._check_at = None if (n_push is not None or self.mounting.method in TURN_SIGNED) else \
            self._buf_start + n_use + int(round(SIGN_CHECK_S * self.rate_hz))
        self._refine_at = None if (n_push is not None or self.mounting.method == "unknown") else \
            self._buf_start + n_use + int(round(REFINE_S * self.rate_hz))
        if n_push is not None:
            self._append(self._dr.push(a[:n_push], w[:n_push]))
            self._append(self._dr.flush())
        else:
            self._push_checked(a, w, self._buf_start)

    def _push_checked(self, a, w, n0: int) -> None:
        """Push samples ``n0 ..`` to the dead reckoning, stopping at each check of the sign
        and each refinement of the mounting."""
        i = 0
        while self._dr is not None:
            due = [c for c in (self._check_at, self._refine_at) if c is not None and n0 + i < c <= n0 + a.shape[0]]
            if not due:
                break
            k = min(due) - n0
            self._append(self._dr.push(a[i:k], w[i:k]))
            i = k
            if self._check_at == n0 + k:
                self._check_sign()
            if self._refine_at == n0 + k and self._dr is not None:
                self._refine()
        if i < a.shape[0] and self._dr is not None:
            self._append(self._dr.push(a[i:], w[i:]))

    def _refine(self) -> None:
        """At sample ``_refine_at``: the mounting again from every sample since it began (see
        ``REFINE_S``); kept where it finds the same forward sign."""
        i1, i0 = self._refine_at, self._refine_from
        self._refine_at = None if i1 - i0 >= REFINE_UNTIL_S * self.rate_hz else i1 + int(round(REFINE_S * self.rate_hz))
        m = self._mounting_of(i0, i1)
        if m is None:
            return
        cur = self.mounting
        # the yaw only: the levelling stays that of the warm-up (its stops), since gravity
        # taken again from a longer stretch moved by up to 0.3 m/s² on simulated drives, and
        # the forward bias the filter had learned at the stops was then wrong
        yaw = _yaw_in_level_frame_of(cur, m)
        if m.method == "unknown" or _opposite(yaw, cur.yaw_rad):
            return                      # a sign is the sign check's business, not this one's
        m = sd.MountingEstimate(cur.gravity_b, cur.mat_lb, yaw, m.method, m.n_samples, m.yaw_sd_rad)
        self.mounting = m
        self._dr.set_mounting(m)

    def _mounting_of(self, i0: int, i1: int) -> sd.MountingEstimate | None:
        """The mounting of raw samples ``i0 .. i1`` (absolute indices), or None where they
        do not tell one."""
        a, w = self._raw(i0, i1)
        try:
            return sd.estimate_mounting_yaw(self.t0_s + (i0 + np.arange(a.shape[0])) / self.rate_hz, a, w)
        except ValueError:
            return None

    def _raw(self, i0: int, i1: int):
        """Raw samples ``i0 .. i1`` (absolute indices) from the history."""
        pa, pw = [], []
        for j0, x, y in self._hist:
            lo, hi = max(i0, j0), min(i1, j0 + x.shape[0])
            if hi > lo:
                pa.append(x[lo - j0:hi - j0])
                pw.append(y[lo - j0:hi - j0])
        return (np.concatenate(pa), np.concatenate(pw)) if pa else (np.zeros((0, 3)), np.zeros((0, 3)))

    def _check_sign(self) -> None:
        """At sample ``_check_at``: do the last ``SIGN_CHECK_WINDOW_S`` show a turn, and does
        it agree with the forward sign in use? (See ``SIGN_CHECK_S``.)"""
        i1 = self._check_at
        i0 = max(self._mount_from, i1 - int(round(SIGN_CHECK_WINDOW_S * self.rate_hz)))
        self._check_at = i1 + int(round(SIGN_CHECK_S * self.rate_hz))
        m = self._mounting_of(i0, i1)
        cur = self.mounting
        # a turn decides; where the sign in use is unknown, so does a start or a gentle turn
        # (the check then goes on, until a turn)
        if m is None or m.method == "unknown" or (m.method not in TURN_SIGNED and cur.method != "unknown"):
            return                                  # still no turn: check again later
        if m.method in TURN_SIGNED:
            self._check_at = None
        if not (cur.method == "unknown" or _opposite(_yaw_in_level_frame_of(cur, m), cur.yaw_rad)):
            return
        # the start-based sign was wrong: the dead reckoning starts again here, with the
        # turns' mounting (its speed unknown at first, as at any start)
        r_s = self.t0_s + i1 / self.rate_hz
        self.sign_restarts_s.append(r_s)
        self._append(self._dr.flush())
        keep = self.time_s < r_s
        self.time_s, self.speed_mps, self.speed_sd_mps = self.time_s[keep], self.speed_mps[keep], self.speed_sd_mps[keep]
        self.mounting = m
        self._mount_from = i1
        # its refinement's base starts where the check's window did
        self._refine_from = i0
        self._refine_at = i1 + int(round(REFINE_S * self.rate_hz))
        # (a turn showed the sign: the vehicle is moving)
        self._dr = sd.StreamingAlongRouteDR(self.rate_hz, m, t0_s=r_s, stillness=self.stillness,
                                            wheelbase_prior=self._wheelbase(), may_be_at_rest=False)

    def _wheelbase(self) -> tuple | None:
        """The wheelbase for a new dead reckoning: what the last one learned, else the prior."""
        if self.wheelbase_prior is None:
            return None
        last = self._dr.wheelbase if self._dr is not None else None
        return last if last is not None else self.wheelbase_prior

    def _append(self, out: sd.SpeedSamples) -> None:
        self.time_s = np.concatenate([self.time_s, out.time_s])
        self.speed_mps = np.concatenate([self.speed_mps, out.speed_mps])
        self.speed_sd_mps = np.concatenate([self.speed_sd_mps, out.speed_sd_mps])


def _mean_speed(sp, t0: float, t1: float) -> tuple[float, float]:
    """The dead-reckoned speed's mean over ``[t0, t1)`` and its sd (at the span's middle),
    from the speed samples ``sp``; where they cover part of the span (a remount's gap lies
    in it) the rest has an unknown speed, and where none lies in it the speed is unknown.
    Samples whose own sd says unknown (:data:`strapdown.speed_filter.UNKNOWN_SPEED_SD`: no
    mounting sign, or no reading of the level, yet) count as uncovered: the mean is that of
    the others, its sd their largest, widened as a gap widens it."""
    lo = int(np.searchsorted(sp.time_s, t0))
    inside = int(np.searchsorted(sp.time_s, t1)) - lo
    if inside <= 0:     # no dead reckoning over the span (no mounting for it)
        return 0.0, UNKNOWN_SPEED_SD
    sds = sp.speed_sd_mps[lo:lo + inside]
    unknown = sds >= UNKNOWN_SPEED_SD
    if unknown.any():
        # part of the span has no speed (its sign or level not known yet): the mean of the
        # rest, whose share of the span is as uncovered as a gap is (a mean mixing the guess
        # and the first reading's level is neither)
        known = ~unknown
        if not known.any():
            return 0.0, UNKNOWN_SPEED_SD
        v = float(np.mean(sp.speed_mps[lo:lo + inside][known]))
        missing = float(np.mean(unknown))
        v_sd = float(np.max(sds[known]))
    else:
        v = float(window_means(sp.time_s, sp.speed_mps, np.array([t0]), np.array([t1]))[0])
        v_sd = float(np.interp(0.5 * (t0 + t1), sp.time_s, sp.speed_sd_mps))
        hi = lo + inside - 1
        step = float(np.median(np.diff(sp.time_s[max(lo - 1, 0):hi + 2]))) if inside > 1 else t1 - t0
        missing = float(np.clip(1.0 - (sp.time_s[hi] - sp.time_s[lo] + step) / (t1 - t0), 0.0, 1.0))
    if missing > UNCOVERED_TOL:
        v_sd = float(np.hypot(v_sd, missing * UNKNOWN_SPEED_SD))
    return v, v_sd


class StreamingFrontEnd:
    """Push uniform-clock IMU samples; get :class:`WindowEvidence` as windows complete.

    Parameters
    ----------
    positioner : RoutePositioner
        Trained; its ``segment_proba`` and preprocessing settings are used.
    rate_hz : float
        The uniform clock's rate: the phone's own.
    t0_s : float
        Time of the first sample, s.
    mounting : strapdown.MountingEstimate or None
        None: estimated from the first ``warmup_s`` of samples.
    stillness : strapdown.StillnessModel or None
        The stationary detector's thresholds. None: calibrated on the same first samples as
        the mounting (the capped fixed thresholds when the mounting is given).
    warmup_s : float
    """

    def __init__(self, positioner, rate_hz: float, *, t0_s: float = 0.0,
                 mounting: sd.MountingEstimate | None = None, stillness: sd.StillnessModel | None = None,
                 warmup_s: float = 60.0):
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number (got {rate_hz!r})")
        self.positioner = positioner
        self.rate_hz = float(rate_hz)
        self.t0_s = float(t0_s)
        self.warmup_s = float(warmup_s)
        self._pre = sd.StreamingPreprocessor(rate_hz, t0_s, positioner.config.preprocess)
        self._speed = SpeedTrack(rate_hz, t0_s=t0_s, mounting=mounting, stillness=stillness, warmup_s=warmup_s,
                                 wheelbase_prior=positioner.wheelbase_prior())
        self._windows = deque()               # (t_start, t_end, proba row) waiting for the speed
        self._t_keep = -np.inf
        self._prev_tc = None         # the last window's centre, s

    def push(self, accel_b, gyro_b) -> list[WindowEvidence]:
        """Add samples (shape (n, 3) each, the next ones on the uniform clock)."""
        a, w = check_imu_chunk(accel_b, gyro_b)
        if a.shape[0] == 0:
            return []
        pre = self._pre.push(a, w)
        if pre.windows.shape[0]:
            proba = self.positioner.segment_proba(pre.windows)
            env = window_envelopes(pre.windows, self.positioner.config.preprocess.rate_out_hz)
            self._windows.extend(zip(pre.t_start_s, pre.t_end_s, proba, env))
        # the raw samples are kept for a restart: a copy, so that a caller may reuse its arrays
        self._speed.push(a.copy(), w.copy(), pre.remounts_s, pre.settled_s)
        return self._ready(final=False)

    @property
    def mounting(self) -> sd.MountingEstimate | None:
        """The mounting in use (None until the warm-up has found it)."""
        return self._speed.mounting

    @property
    def stillness(self) -> sd.StillnessModel | None:
        return self._speed.stillness

    @property
    def remounts_s(self) -> list[float]:
        """When P found that the phone moved in its holder, s."""
        return self._speed.remounts_s

    @property
    def settled_s(self) -> list[float]:
        """Where the dead reckoning began again after each remount (the phone surely lay in
        its new attitude), s."""
        return self._speed.settled_s

    def flush(self) -> list[WindowEvidence]:
        """The windows still waiting at the end of the drive."""
        self._speed.flush()
        return self._ready(final=True)

    def _ready(self, final: bool) -> list[WindowEvidence]:
        out = []
        sp = self._speed
        while self._windows:
            t0, t1, p, env = self._windows[0]
            have_dr = sp.time_s.size and sp.time_s[-1] >= t1
            if not (have_dr or final):
                break
            self._windows.popleft()
            tc = 0.5 * (t0 + t1)
            # the speed over the step the filters take, from the last window's centre to this
            # one's (the first window: from its start), not over the window itself: the
            # window's mean is the speed at its centre, a second after the step's middle, and
            # the filters moved from one centre to the next by it (braking into a stop from
            # 12 m/s, 12 m short; the simulated car's estimates sat 4.3 m behind the truth at
            # its stops, 20 validation and test drives)
            a = t0 if self._prev_tc is None else min(self._prev_tc, tc)
            v, v_sd = _mean_speed(sp, a, tc) if tc > a else _mean_speed(sp, t0, t1)
            self._prev_tc = tc
            out.append(WindowEvidence(float(tc), float(t0), float(t1), p, v, v_sd, env))
        # keep the DR samples the next windows can still need (they start after the last one)
        if out:
            self._t_keep = out[-1].time_s - 0.5 * self.positioner.config.preprocess.window_s
        if sp.time_s.size:
            # (from a second before the next step's start: _mean_speed reads the sample
            # before a span for the samples' spacing, in chunks as in one push)
            keep = (self._windows[0][0] if self._windows else self._t_keep) - 1.0
            sp.keep_from(keep if self._prev_tc is None else min(keep, self._prev_tc - 1.0))
        return out
