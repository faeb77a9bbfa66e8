"""Along-route dead reckoning as samples arrive (real time).

The same model as :func:`strapdown.along_route_dead_reckoning` (the shared
:class:`strapdown.speed_filter.SpeedFilter`, the same causal low-pass and decimation), with
two differences that a real-time estimator cannot avoid:

- the mounting is given (estimate it with :func:`strapdown.estimate_mounting_yaw` from a
  first stretch of driving, or from an earlier drive with the phone in the same holder);
- standing still is judged once ``margin_s`` plus half a window of later samples have
  arrived (the output lags by that), from a still run that has lasted ``min_duration_s``
  plus both margins up to then; the batch detector also counts a long run's first samples,
  which would need the whole run's future.

Chunking does not matter: any split of the same samples gives the same stationary flags and
the same speeds up to rounding (the low-pass state carried across chunks).
"""
from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np
from scipy import signal

from .dead_reckoning import MountingEstimate, _nhc_sos
from .speed_filter import UNKNOWN_SPEED_SD, SpeedFilter
from .lean import LeanCompensator
from .preprocess import check_imu_chunk
from .saturation import SaturationDetector, forward_share
from .stationary import StillnessModel, sway_highpass, sway_initial_state

__all__ = ["StreamingAlongRouteDR", "SpeedSamples"]


class SpeedSamples(NamedTuple):
    time_s: np.ndarray       #: shape (m,), s, the decimated clock
    speed_mps: np.ndarray    #: shape (m,), forward speed, m/s
    speed_sd_mps: np.ndarray  #: shape (m,), its 1-sigma, m/s
    stationary: np.ndarray   #: shape (m,), bool: a zero-velocity update was applied

    def distance_m(self) -> np.ndarray:
        """Distance travelled since the first sample at each sample, m (trapezoidal)."""
        v, t = self.speed_mps, self.time_s
        return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])


class StreamingAlongRouteDR:
    """Push uniform-clock accelerometer and gyroscope samples, get speed samples.

    The stationary detector needs ``margin_s`` plus half a ``window_s`` of samples after the
    one it judges, so the output lags the input by that much (1 s by default); call
    :meth:`flush` at the end of a recording for the last samples. Samples clipped at the
    accelerometer's full scale widen the speed's uncertainty, as in the batch dead reckoning
    (:mod:`strapdown.saturation`).

    Parameters
    ----------
    rate_hz : float
        Input sampling rate (uniform clock).
    mounting : MountingEstimate
        How the phone sits in the vehicle.
    t0_s : float
        Time of the first sample, s.
    decimate_hz : float
        Rate of the filter (and of the output).
    initial_speed_sd : float
        Uncertainty of the initial speed (taken as 0), m/s; the default assumes nothing
        (a standing start is caught by the first zero-velocity update).
    stillness : StillnessModel or None
        The stationary detector's thresholds (:func:`strapdown.calibrate_stillness` on a first
        stretch of the drive, as for the mounting); None: the capped fixed thresholds.
    min_duration_s, margin_s :
        The stationary detector's run-length rule, as in :func:`strapdown.detect_stationary`.
    wheelbase_prior : (float, float) or None
        Mean and sd of the wheelbase, m: the filter then reads the axle echo, as
        :func:`strapdown.along_route_dead_reckoning` does with the same argument.
    **filter_kw :
        ``accel_noise``, ``bias_walk``, ``zupt_sd``, ``nhc_min_turn_rate``, ``nhc_sd_rel`` of
        :class:`strapdown.speed_filter.SpeedFilter`.
    """

    def __init__(self, rate_hz: float, mounting: MountingEstimate, *, t0_s: float = 0.0,
                 decimate_hz: float = 20.0, initial_speed_sd: float = 15.0,
                 stillness: StillnessModel | None = None, min_duration_s: float = 1.0,
                 margin_s: float = 0.5, wheelbase_prior: tuple | None = None, **filter_kw):
        if not rate_hz > 0:
            raise ValueError(f"rate_hz must be positive (got {rate_hz!r})")
        self.rate_hz = float(rate_hz)
        self.mounting = mounting
        self.t0_s = float(t0_s)
        self._mat = mounting.mat_vb
        self._unknown_sign = mounting.method == "unknown"   # then the speed is a guess (sd 30)
        self._g = float(np.linalg.norm(mounting.gravity_b))
        self._sos = signal.butter(2, min(0.4 * decimate_hz, 0.45 * rate_hz), fs=rate_hz, output="sos")
        self._zi_a = np.zeros((self._sos.shape[0], 2, 4))   # the force and its clipped share
        self._sat = SaturationDetector()
        self._sos_nhc = _nhc_sos(rate_hz)     # lateral force and yaw rate for the turn speed
        self._zi_nhc = np.zeros((self._sos_nhc.shape[0], 2, 2))
        #: a two-wheeler's lean into turns (:class:`strapdown.lean.LeanCompensator`)
        self.lean = LeanCompensator(rate_hz, self._g)
        self._step = max(1, int(round(rate_hz / decimate_hz)))
        self.stillness = StillnessModel.fixed() if stillness is None else stillness
        self._w = max(3, int(round(self.stillness.window_s * rate_hz)))
        self._half = (self._w - 1) // 2                 # samples after the centre of a window
        self._margin = int(round(margin_s * rate_hz))
        self._need = int(round(min_duration_s * rate_hz)) + 2 * self._margin
        self._tol_a, self._tol_w = self.stillness.accel_tol, self.stillness.gyro_tol
        self._sos_sway = None
        if self.stillness.sway:       # a rider's sway: the rotation term is high-passed
            self._tol_w = self.stillness.gyro_hp_tol
            self._sos_sway = sway_highpass(rate_hz)
            self._zi_sway = None          # set from the first sample (sway_initial_state)
        self._hist_a = np.zeros((0, 4))   # raw a and |a|², global indices [_hist0, _n)
        self._hist_w = np.zeros(0)        # |ω|² (of the high-passed ω where a rider sways)
        self._hist0 = 0
        self._n_still = 0            # still flags computed for [0, _n_still)
        self._runs = np.zeros(0, np.int64)  # run length of still ending at each index [_runs0, _n_still)
        self._runs0 = 0
        self._run = 0
        self._quiet = deque()        # [first, last] centres where the still test passed (the echo's)
        self._pending = deque()      # decimated samples waiting for their stationary flag
        self._n = 0
        self._kf = SpeedFilter(initial_speed_sd=initial_speed_sd, wheelbase_prior=wheelbase_prior,
                               yaw_sd=mounting.yaw_sd_rad, **filter_kw)
        self._echo = None
        self._echoes = {}            # axle-echo readings waiting for their decimated sample
        if wheelbase_prior is not None:
            from .axle_echo import AxleEcho

            self._echo = AxleEcho(rate_hz, self._step)
        self._prev = None            # (time, forward force, clipped share) of the last decimated sample

    @property
    def wheelbase(self) -> tuple | None:
        """(mean, sd) of the wheelbase so far, m, or None without the axle echo."""
        return self._kf.wheelbase

    @property
    def bias(self) -> float:
        """The speed filter's forward-accelerometer bias so far, m/s²."""
        return self._kf.bias

    @property
    def bias_sd(self) -> float:
        """Its sd, m/s²."""
        return self._kf.bias_sd

    @property
    def began_at_rest(self) -> bool | None:
        """Whether the first zero-velocity update came before the vehicle had moved (None:
        none yet)."""
        return self._kf.began_at_rest

    @property
    def latency_s(self) -> float:
        """How far the output lags the input, s."""
        return (self._half + self._margin) / self.rate_hz

    def set_mounting(self, mounting: MountingEstimate) -> None:
        """Use ``mounting`` for the samples pushed from now on (a refined estimate of the
        same holder, in the same level frame: the speed filter's state carries over, and the
        low-pass state of the vehicle-frame acceleration turns with the yaw, which is exact for
        a filter that acts on each axis alone; the turn speed's low-pass keeps its state, off
        by the small change of the lateral axis)."""
        d = mounting.yaw_rad - self.mounting.yaw_rad
        c, s = np.cos(d), np.sin(d)
        zx, zy = self._zi_a[..., 0].copy(), self._zi_a[..., 1].copy()
        self._zi_a[..., 0], self._zi_a[..., 1] = c * zx + s * zy, -s * zx + c * zy
        self.lean.turn(d)
        self.mounting = mounting
        self._mat = mounting.mat_vb
        self._unknown_sign = mounting.method == "unknown"
        self._g = self.lean.gravity = float(np.linalg.norm(mounting.gravity_b))
        self._kf.yaw_sd = mounting.yaw_sd_rad

    def push(self, accel_b, gyro_b) -> SpeedSamples:
        """Add samples (shape (n, 3) each, the next ones on the uniform clock); returns the
        speed at the decimated samples that could be decided."""
        a, w = check_imu_chunk(accel_b, gyro_b)
        m = a.shape[0]
        if m:
            a_v = a @ self._mat.T
            w_v = w @ self._mat.T
            a_v[:, 2] -= self._g
            # the clipped axes as much as they point forward, through the force's own low-pass
            # (as the batch dead reckoning weighs them, then filters)
            sat = forward_share(self._sat.push(a), self._mat)
            a_f, self._zi_a = signal.sosfilt(self._sos, np.column_stack([a_v, sat]), axis=0, zi=self._zi_a)
            a_lat = self.lean.push(a_v[:, 1], w_v)
            nhc, self._zi_nhc = signal.sosfilt(self._sos_nhc, np.column_stack([a_lat, w_v[:, 2]]), axis=0,
                                               zi=self._zi_nhc)
            if self._echo is not None:
                self._echoes.update(self._echo.push(a_v[:, 2]))
            gidx = self._n + np.arange(m)
            for i in np.flatnonzero(gidx % self._step == 0):
                self._pending.append((int(gidx[i]), a_f[i, 0], nhc[i, 0], nhc[i, 1], max(a_f[i, 3], 0.0)))
            self._hist_a = np.concatenate([self._hist_a, np.column_stack([a, np.sum(a * a, axis=1)])])
            if self._sos_sway is not None:
                if self._zi_sway is None:
                    self._zi_sway = sway_initial_state(self._sos_sway, w[0])
                w_s, self._zi_sway = signal.sosfilt(self._sos_sway, w, axis=0, zi=self._zi_sway)
            else:
                w_s = w
            self._hist_w = np.concatenate([self._hist_w, np.sum(w_s * w_s, axis=1)])
            self._n += m
            self._update_still(self._n - 1 - self._half)
        return self._decide(self._n_still - 1 - self._margin)

    def flush(self) -> SpeedSamples:
        """The samples still waiting at the end of the input (judged not stationary, as the
        batch detector judges the end of a recording)."""
        return self._decide(self._n - 1)

    def _update_still(self, last: int) -> None:
        """Still flags (centred window) and run lengths up to global index ``last``."""
        first = self._n_still
        if last < first:
            return
        c = np.arange(first, last + 1)
        lo, hi = c - (self._w - 1 - self._half), c + self._half  # inclusive window
        ha, hw, h0 = self._hist_a, self._hist_w, self._hist0
        # the SHOE terms of strapdown.stationary over whole windows
        c = np.concatenate([np.zeros((1, 4)), np.cumsum(ha, axis=0)])
        cw = np.concatenate([[0.0], np.cumsum(hw)])
        lo_c, hi_c = np.maximum(lo - h0, 0), hi - h0 + 1
        m = (c[hi_c] - c[lo_c]) / self._w
        var_a = np.maximum(m[:, 3] - np.sum(m[:, :3] ** 2, axis=1), 0.0)
        mean_w2 = (cw[hi_c] - cw[lo_c]) / self._w
        ok = (var_a < self._tol_a ** 2) & (mean_w2 < self._tol_w ** 2) & (lo >= 0)
        runs = np.empty(ok.size, np.int64)
        r = self._run
        for i in range(ok.size):
            r = r + 1 if ok[i] else 0
            runs[i] = r
        self._run = r
        self._runs = np.concatenate([self._runs, runs])
        if self._echo is not None and self._echo.enabled and ok.any():
            # the runs of passing centres, for the echo's broad search (SpeedFilter.echo_update)
            d = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
            for a, b in zip(np.flatnonzero(d == 1) + first, np.flatnonzero(d == -1) + first - 1):
                if self._quiet and self._quiet[-1][1] == a - 1:
                    self._quiet[-1][1] = int(b)
                else:
                    self._quiet.append([int(a), int(b)])
        self._n_still = last + 1
        # keep only the history later windows and decisions can still need
        keep_from = max(self._n_still - self._w, 0)
        if keep_from > self._hist0:
            self._hist_a, self._hist_w = self._hist_a[keep_from - h0:], self._hist_w[keep_from - h0:]
            self._hist0 = keep_from

    def _quiet_before(self, k: int) -> bool:
        """Whether the still test passed at a centre in the echo window that ends at sample
        ``k`` (the window's samples ``k - window + 1 .. k``); forgets the runs before it."""
        first = k - self._echo.window + 1
        while self._quiet and self._quiet[0][1] < first:
            self._quiet.popleft()
        return bool(self._quiet) and self._quiet[0][0] <= k

    def _decide(self, last: int) -> SpeedSamples:
        """Run the filter over the pending decimated samples up to global index ``last``."""
        out_t, out_v, out_sd, out_st = [], [], [], []
        while self._pending and self._pending[0][0] <= last:
            k, af, alat, wz, sat = self._pending.popleft()
            j = k + self._margin  # the run must reach margin samples past k
            st = j < self._n_still and self._runs[j - self._runs0] >= self._need
            t = self.t0_s + k / self.rate_hz
            if self._prev is None:
                v, sd = self._kf.speed, self._kf.speed_sd
                st = False
            else:
                v, sd = self._kf.step(t - self._prev[0], self._prev[1], bool(st), alat, wz, self._prev[2])
                st = self._kf.zupt
                ac = self._echoes.pop(k, None)
                if ac is not None and self._kf.echo_update(ac, self.rate_hz, quiet=self._quiet_before(k)):
                    v, sd = self._kf.speed, self._kf.speed_sd
            self._prev = (t, af, sat)
            if self._unknown_sign or not self._kf.level_known:
                sd = max(sd, UNKNOWN_SPEED_SD)
            out_t.append(t); out_v.append(v); out_sd.append(sd); out_st.append(bool(st))
        # run lengths before the next pending sample's index + margin are not needed again
        nxt = self._pending[0][0] if self._pending else self._n
        drop = min(nxt + self._margin, self._n_still) - self._runs0
        if drop > 0:
            self._runs = self._runs[drop:]
            self._runs0 += drop
        return SpeedSamples(np.asarray(out_t), np.asarray(out_v), np.asarray(out_sd), np.asarray(out_st, bool))
