"""Real-time positioning: push IMU samples as they arrive, get positions as windows finish.

:class:`OnlineLocator` runs the same pieces as :meth:`RoutePositioner.locate` in a causal
way: the streaming preprocessing P (bit for bit the batch one), the segmentor, a streaming
along-route dead reckoning (:class:`strapdown.StreamingAlongRouteDR`) and the same HMM and
Kalman filter step (``fusion.positioner._Fuser``). Two things differ from the batch
``locate``, both because the future is not known:

- the phone's mounting in the vehicle is estimated from the first ``warmup_s`` of the drive
  (or given); until then, finished windows wait, and they come out together once it is known;
- standing still is judged with a lag of 1.5 s, so each window comes out about 1.5 s after
  its last sample.

Typical use with samples already on a uniform clock (``Recording.aligned`` makes one)::

    loc = OnlineLocator(positioner, rate_hz=100.0)
    for acc, gyr in chunks:                 # (n, 3) arrays, any n
        for fix in loc.push(acc, gyr):
            print(fix.time_s, fix.s_m, fix.s_sd_m)
    loc.flush()
"""
from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np

import strapdown as sd

from strapdown.preprocess import check_imu_chunk

from .positioner import RoutePositioner, _Fuser, _window_means

__all__ = ["OnlineLocator", "OnlineFix"]


class OnlineFix(NamedTuple):
    """The position after one window."""

    time_s: float        #: centre of the window, s
    s_m: float           #: distance along the route (HMM + Kalman filter), m
    s_sd_m: float        #: its 1-sigma, m
    speed_mps: float     #: fused speed, m/s
    segment_hmm: int     #: the HMM's most probable segment
    segment_paper: int   #: the paper's logic L on the segmentor's output
    segment_raw: int     #: the segmentor's most probable segment
    lat_deg: float
    lon_deg: float


class OnlineLocator:
    """Locate a drive along a trained positioner's route while it is recorded.

    Parameters
    ----------
    positioner : RoutePositioner
        Trained (``fit`` or ``load``).
    rate_hz : float
        Rate of the uniform clock the samples come on: the phone's own rate. (Resampling
        to a lower rate without a low-pass filter first aliases road vibration into the
        band the segmentor sees; P itself filters before it resamples.)
    t0_s : float
        Time of the first sample, s.
    mounting : strapdown.MountingEstimate or None
        How the phone sits in the vehicle; None: estimated from the first ``warmup_s``.
    warmup_s : float
        Driving time to estimate the mounting from (retried every 10 s after that until
        it succeeds).
    """

    def __init__(self, positioner: RoutePositioner, rate_hz: float, *, t0_s: float = 0.0,
                 mounting: sd.MountingEstimate | None = None, warmup_s: float = 60.0):
        if not hasattr(positioner, "class_prior_"):
            raise RuntimeError("this RoutePositioner is not trained: call fit() or load() first")
        self.positioner = positioner
        self.rate_hz = float(rate_hz)
        self.t0_s = float(t0_s)
        self.warmup_s = float(warmup_s)
        self.mounting = mounting
        self._pre = sd.StreamingPreprocessor(rate_hz, t0_s, positioner.config.preprocess)
        self._dr = None if mounting is None else sd.StreamingAlongRouteDR(rate_hz, mounting, t0_s=t0_s)
        self._buf_a, self._buf_w = [], []     # raw samples kept until the mounting is known
        self._n = 0
        self._n_try = max(int(round(self.warmup_s * self.rate_hz)), 2)
        self._dr_t, self._dr_v, self._dr_sd = np.zeros(0), np.zeros(0), np.zeros(0)
        self._windows = deque()               # (t_start, t_end, proba row) not yet fused
        self._fuser = None
        self._t_keep = -np.inf
        self._paper_prev = 0 if positioner.config.start == "start" else None

    def push(self, accel_b, gyro_b) -> list[OnlineFix]:
        """Add samples (shape (n, 3) each, the next ones on the uniform clock)."""
        a, w = check_imu_chunk(accel_b, gyro_b)
        if a.shape[0] == 0:
            return []
        pre = self._pre.push(a, w)
        if pre.windows.shape[0]:
            proba = self.positioner.segment_proba(pre.windows)
            self._windows.extend(zip(pre.t_start_s, pre.t_end_s, proba))
        self._n += a.shape[0]
        if self._dr is None:
            self._buf_a.append(a)
            self._buf_w.append(w)
            # the mounting is estimated from exactly the first warmup_s (then +10 s, ...) of
            # samples, whatever the chunks, so that chunking does not change the result
            while self._dr is None and self._n >= self._n_try:
                self._try_mounting(self._n_try)
        else:
            self._feed_dr(a, w)
        return self._fuse(final=False)

    def flush(self) -> list[OnlineFix]:
        """The windows still waiting at the end of the drive."""
        if self._dr is None and self._buf_a:
            self._try_mounting(self._n)
        if self._dr is not None:
            self._append_dr(self._dr.flush())
        return self._fuse(final=True)

    # ------------------------------------------------------------------ internals
    def _try_mounting(self, n_use: int) -> None:
        a, w = np.concatenate(self._buf_a), np.concatenate(self._buf_w)
        self._buf_a, self._buf_w = [a], [w]
        t = self.t0_s + np.arange(n_use) / self.rate_hz
        try:
            self.mounting = sd.estimate_mounting_yaw(t, a[:n_use], w[:n_use])
        except ValueError:
            self._n_try = n_use + int(round(10.0 * self.rate_hz))
            return
        self._dr = sd.StreamingAlongRouteDR(self.rate_hz, self.mounting, t0_s=self.t0_s)
        self._buf_a, self._buf_w = [], []
        self._feed_dr(a, w)

    def _feed_dr(self, a, w) -> None:
        self._append_dr(self._dr.push(a, w))

    def _append_dr(self, out: sd.SpeedSamples) -> None:
        self._dr_t = np.concatenate([self._dr_t, out.time_s])
        self._dr_v = np.concatenate([self._dr_v, out.speed_mps])
        self._dr_sd = np.concatenate([self._dr_sd, out.speed_sd_mps])

    def _fuse(self, final: bool) -> list[OnlineFix]:
        fixes = []
        pos = self.positioner
        mids = pos.segments.midpoints_m
        while self._windows:
            t0, t1, p = self._windows[0]
            have_dr = self._dr_t.size and self._dr_t[-1] >= t1
            if not (have_dr or final):
                break
            self._windows.popleft()
            tc = 0.5 * (t0 + t1)
            if self._dr_t.size:
                v = float(_window_means(self._dr_t, self._dr_v, np.array([t0]), np.array([t1]))[0])
                v_sd = float(np.interp(tc, self._dr_t, self._dr_sd))
            else:  # the mounting was never found: the speed is unknown
                v, v_sd = 0.0, 30.0
            if self._fuser is None:
                self._fuser = _Fuser(pos, t_first=tc)
            s, s_sd, speed, _, _ = self._fuser.step(tc, p, v, v_sd)
            raw = int(np.argmax(p))
            if self._paper_prev is None:
                self._paper_prev = raw
            elif 0 <= raw - self._paper_prev <= 1:
                self._paper_prev = raw
            lat, lon = pos.route.at(s)
            fixes.append(OnlineFix(float(tc), float(s), float(s_sd), float(speed), int(np.argmax(self._fuser.alpha)),
                                   int(self._paper_prev), raw, float(lat), float(lon)))
        # keep the DR samples the next windows can still need (they start after the last one)
        if fixes:
            self._t_keep = fixes[-1].time_s - 0.5 * pos.config.preprocess.window_s
        if self._dr_t.size:
            start = self._windows[0][0] if self._windows else self._t_keep
            keep = self._dr_t >= start - 1.0
            self._dr_t, self._dr_v, self._dr_sd = self._dr_t[keep], self._dr_v[keep], self._dr_sd[keep]
        return fixes
