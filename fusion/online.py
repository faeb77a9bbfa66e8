"""Real-time positioning: push IMU samples as they arrive, get positions as windows finish.

:class:`OnlineLocator` is the streaming front end (:mod:`fusion.frontend`: streaming P,
the segmentor, the streaming along-route dead reckoning) followed by the same fuser that
:meth:`RoutePositioner.locate` runs: ``locate`` is this class replayed over a whole
recording, so the two give the same numbers. Because the future is not known:

- the phone's mounting in the vehicle is estimated from the first ``warmup_s`` of the drive
  (or given); until then, finished windows wait, and they come out together once it is known;
- standing still is judged with a lag of about 1 s, so each window comes out about 1 s after
  its last sample.

Typical use with samples already on a uniform clock (``Recording.aligned`` makes one)::

    loc = OnlineLocator(positioner, rate_hz=100.0)
    for acc, gyr in chunks:                 # (n, 3) arrays, any n
        for fix in loc.push(acc, gyr):
            print(fix.time_s, fix.s_m, fix.s_sd_m)
    loc.flush()
"""
from __future__ import annotations

from typing import NamedTuple

import strapdown as sd

from .frontend import StreamingFrontEnd, WindowEvidence
from .fuser import Fuser
from .positioner import RoutePositioner

__all__ = ["OnlineLocator", "OnlineFix"]


class OnlineFix(NamedTuple):
    """The position after one window."""

    time_s: float        #: centre of the window, s
    s_m: float           #: distance along the route (joint filter, posterior median: the position reported), m
    s_sd_m: float        #: the posterior sd (about the mean), m
    speed_mps: float     #: posterior mean speed, m/s
    segment_hmm: int     #: the segment-level HMM's most probable segment
    segment_paper: int   #: the paper's logic L on the segmentor's output
    segment_raw: int     #: the segmentor's most probable segment
    lat_deg: float
    lon_deg: float
    s_q05_m: float = float("nan")   #: 5 % quantile, m
    s_q95_m: float = float("nan")   #: 95 % quantile, m
    multimodal: bool = False        #: the belief has more than one separate mode
    on_route_prob: float = 1.0      #: chance that the vehicle is on the route (not off it, beside ``s_m``)
    s_mean_m: float = float("nan")  #: posterior mean, m (the 2-sigma band is ``s_mean_m ± 2 s_sd_m``)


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
    warmup_s : float, optional
        Driving time to estimate the mounting from (retried every 10 s after that until
        it succeeds); default ``positioner.config.warmup_s``.
    lag_windows : int
        Fixed-lag smoothing: each fix comes ``lag_windows`` windows late (one window per
        stride, 1 s by default) and uses the evidence of those later windows (0: filtered,
        no delay). The windows still pending at :meth:`flush` get what evidence there is.
    """

    def __init__(self, positioner: RoutePositioner, rate_hz: float, *, t0_s: float = 0.0,
                 mounting: sd.MountingEstimate | None = None, warmup_s: float | None = None,
                 lag_windows: int = 0):
        if not hasattr(positioner, "class_prior_"):
            raise RuntimeError("this RoutePositioner is not trained: call fit() or load() first")
        if isinstance(lag_windows, bool) or not isinstance(lag_windows, int) or lag_windows < 0:
            raise ValueError(f"lag_windows must be an integer >= 0 (got {lag_windows!r})")
        self.lag_windows = lag_windows
        self._pending = []          # (evidence, fuser step) of windows not yet reported
        self.positioner = positioner
        self._front = StreamingFrontEnd(positioner, rate_hz, t0_s=t0_s, mounting=mounting,
                                        warmup_s=positioner.config.warmup_s if warmup_s is None else warmup_s)
        positioner.check_rate(rate_hz, stacklevel=3)    # a RateWarning where the model learned a wider band
        self._fuser = None
        self._k = 0

    @property
    def mounting(self):
        """The mounting in use (None until it is known)."""
        return self._front.mounting

    def push(self, accel_b, gyro_b) -> list[OnlineFix]:
        """Add samples (shape (n, 3) each, the next ones on the uniform clock)."""
        return self._fuse(self._front.push(accel_b, gyro_b))

    def flush(self) -> list[OnlineFix]:
        """The windows still waiting at the end of the drive."""
        fixes = self._fuse(self._front.flush())
        if self._pending:
            jf = self._fuser.jf
            first = len(jf.history) - len(self._pending)
            for (ev, st), b in zip(self._pending, jf.smoothed_beliefs(first)):
                fixes.append(self._fix(ev, st, jf._estimate_of(*b)))
            self._pending = []
        return fixes

    def _fix(self, ev: WindowEvidence, st, j) -> OnlineFix:
        lat, lon = self.positioner.route.at(j.s_m)
        return OnlineFix(ev.time_s, j.s_m, j.s_sd_m, j.speed_mps, st.segment_hmm, st.segment_paper,
                         st.segment_raw, float(lat), float(lon), j.s_q05_m, j.s_q95_m, j.multimodal,
                         j.on_route_prob, j.s_mean_m)

    def _fuse(self, evidence: list[WindowEvidence]) -> list[OnlineFix]:
        fixes = []
        K = self.lag_windows
        for ev in evidence:
            if self._fuser is None:
                self._fuser = Fuser(self.positioner, t_first=ev.time_s, keep_history=K > 0)
            st = self._fuser.step(ev.time_s, ev.proba, ev.speed_mps, ev.speed_sd_mps, window=self._k,
                                  envelope=ev.envelope)
            self._k += 1
            if K == 0:
                fixes.append(self._fix(ev, st, st.joint))
                continue
            self._pending.append((ev, st))
            hist = self._fuser.jf.history
            if len(self._pending) > K:
                ev0, st0 = self._pending.pop(0)
                fixes.append(self._fix(ev0, st0, self._fuser.jf.fixed_lag(K)))
            del hist[: max(0, len(hist) - (K + 1))]     # only the last K + 1 windows are needed
        return fixes
