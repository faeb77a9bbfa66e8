"""The paper's preprocessing P (Or et al., section II-C), in a batch and a streaming form.

P takes accelerometer and gyroscope samples on one uniform clock and:

1. low-passes them at ``cutoff_hz`` (10 Hz; a causal Butterworth filter, so that a phone
   running P live and a training run over a whole recording produce the same numbers);
2. resamples to ``rate_out_hz`` (20 Hz) by linear interpolation of the filtered signal;
3. rotates to the level frame ``l`` (z along gravity) and subtracts gravity from z;
4. cuts windows of ``window_s`` (2 s) every ``stride_s`` (2 s): shape (n_windows, 40, 6),
   channels ``[ax, ay, az, wx, wy, wz]`` (m/s², rad/s) in the level frame.

The gravity direction is estimated causally, from quasi-static samples: those whose
specific-force magnitude is within ``static_accel_tol`` of its running median and whose
rotation rate is below ``static_gyro_tol``. Braking, accelerating and turning fail one of
the two tests, so they do not tilt the estimate. The estimate at a time uses only samples
up to that time; both forms share it, which is why they agree to the last bit.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import signal


__all__ = ["PreprocessConfig", "Preprocessed", "preprocess", "preprocess_uniform",
           "StreamingPreprocessor", "estimate_gravity", "MIN_RATE_HZ", "check_imu_chunk"]

#: The lowest input rate P accepts, Hz: half the output rate would leave nothing to
#: interpolate between; below 10 Hz a 2 s window holds fewer than 20 real samples.
MIN_RATE_HZ = 10.0


@dataclass(frozen=True)
class PreprocessConfig:
    """Parameters of P. The defaults are the paper's."""

    cutoff_hz: float = 10.0
    rate_out_hz: float = 20.0
    window_s: float = 2.0
    stride_s: float = 2.0
    filter_order: int = 4
    static_accel_tol: float = 0.4   # m/s², |‖f‖ − median ‖f‖| for a quasi-static sample
    static_gyro_tol: float = 0.15   # rad/s, ‖ω‖ for a quasi-static sample

    def __post_init__(self):
        for name in ("cutoff_hz", "rate_out_hz", "window_s", "stride_s", "static_accel_tol",
                     "static_gyro_tol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"PreprocessConfig.{name} must be a positive number (got {v!r})")
        if not isinstance(self.filter_order, int) or not 1 <= self.filter_order <= 10:
            raise ValueError(f"PreprocessConfig.filter_order must be an integer in 1..10 "
                             f"(got {self.filter_order!r})")
        n = self.window_s * self.rate_out_hz
        if abs(n - round(n)) > 1e-9 or round(n) < 2:
            raise ValueError(f"window_s * rate_out_hz must be a whole number of samples >= 2 "
                             f"(got {n!r})")
        m = self.stride_s * self.rate_out_hz
        if abs(m - round(m)) > 1e-9 or round(m) < 1:
            raise ValueError(f"stride_s * rate_out_hz must be a whole number of samples (got {m!r})")

    @property
    def window_samples(self) -> int:
        return int(round(self.window_s * self.rate_out_hz))

    @property
    def stride_samples(self) -> int:
        return int(round(self.stride_s * self.rate_out_hz))

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


class Preprocessed(NamedTuple):
    """What P gives."""

    windows: np.ndarray   #: shape (n_windows, window_samples, 6), level frame, m/s² and rad/s
    t_start_s: np.ndarray  #: shape (n_windows,), time of each window's first sample, s
    t_end_s: np.ndarray    #: shape (n_windows,), time of each window's last sample + 1/rate, s
    time_s: np.ndarray     #: shape (n_out,), the 20 Hz clock, s
    signals: np.ndarray    #: shape (n_out, 6), the 20 Hz level-frame signals
    gravity_b: np.ndarray  #: shape (n_out, 3), the causal gravity estimate in use, m/s²


def _check_rate(rate_hz: float, where: str = "") -> None:
    if not np.isfinite(rate_hz) or rate_hz < MIN_RATE_HZ * (1.0 - 1e-6):
        raise ValueError(
            f"sampling rate {rate_hz:.3g} Hz is too low for P{where}: at least {MIN_RATE_HZ:g} Hz "
            f"is needed (phones give 100 to 420 Hz)")


def _design(cfg: PreprocessConfig, rate_in_hz: float):
    if cfg.cutoff_hz >= 0.5 * rate_in_hz * 0.98:
        return None  # the input is already band-limited below the cut-off
    return signal.butter(cfg.filter_order, cfg.cutoff_hz, btype="low", fs=rate_in_hz, output="sos")


class _GravityTracker:
    """Causal, robust gravity estimate: running mean of quasi-static samples.

    The reference magnitude is the median specific-force norm of the first
    ``_N_REF`` samples seen (re-evaluated every 20 samples while they accumulate).
    """

    _N_REF = 4000

    def __init__(self, cfg: PreprocessConfig):
        self.cfg = cfg
        self.sum = np.zeros(3)
        self.count = 0
        self.n = 0
        self.norms: list[float] = []
        self.med = 0.0
        self.all_sum = np.zeros(3)

    def update(self, accel: np.ndarray, gyro: np.ndarray) -> np.ndarray:
        """Feed filtered output-rate samples; returns the estimate after each, shape (n, 3)."""
        out = np.empty_like(accel)
        norm = np.linalg.norm(accel, axis=1)
        wn = np.linalg.norm(gyro, axis=1)
        tol_a, tol_w = self.cfg.static_accel_tol, self.cfg.static_gyro_tol
        for i in range(accel.shape[0]):
            self.n += 1
            self.all_sum += accel[i]
            if len(self.norms) < self._N_REF:
                self.norms.append(float(norm[i]))
                if self.n < 50 or self.n % 20 == 0:
                    self.med = float(np.median(self.norms))
            if abs(norm[i] - self.med) < tol_a and wn[i] < tol_w:
                self.sum += accel[i]
                self.count += 1
            out[i] = self.sum / self.count if self.count >= 10 else self.all_sum / self.n
        return out


def estimate_gravity(accel_b, gyro_b, config: PreprocessConfig | None = None) -> np.ndarray:
    """Whole-recording robust gravity estimate in the body frame, m/s², shape (3,).

    The mean specific force over quasi-static samples (see the module docstring), for
    offline use (mounting estimation, alignment). ``accel_b``, ``gyro_b``: shape (n, 3).
    """
    cfg = config or PreprocessConfig()
    accel_b = np.asarray(accel_b, float)
    gyro_b = np.asarray(gyro_b, float)
    norm = np.linalg.norm(accel_b, axis=1)
    ok = (np.abs(norm - np.median(norm)) < cfg.static_accel_tol) & \
         (np.linalg.norm(gyro_b, axis=1) < cfg.static_gyro_tol)
    if ok.sum() < 10:
        return accel_b.mean(axis=0)
    return accel_b[ok].mean(axis=0)


def _level(accel_b, gyro_b, grav_b):
    """Rotate each sample into the level frame of its gravity estimate; subtract |g| from z.

    Vectorised form of :func:`strapdown.rotations.level_rotation` (``mat_lb = Ry Rx``).
    """
    gx, gy, gz = grav_b[:, 0], grav_b[:, 1], grav_b[:, 2]
    roll = np.arctan2(gy, gz)
    pitch = np.arctan2(-gx, np.hypot(gy, gz))
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    out = np.empty((accel_b.shape[0], 6))
    for o, v in ((0, accel_b), (3, gyro_b)):
        x, y, z = v[:, 0], v[:, 1], v[:, 2]
        y1 = cr * y - sr * z          # Rx(roll)
        z1 = sr * y + cr * z
        out[:, o] = cp * x + sp * z1  # Ry(pitch)
        out[:, o + 1] = y1
        out[:, o + 2] = -sp * x + cp * z1
    out[:, 2] -= np.linalg.norm(grav_b, axis=1)
    return out


def _windows(sig: np.ndarray, t: np.ndarray, cfg: PreprocessConfig):
    w, s = cfg.window_samples, cfg.stride_samples
    n = 0 if sig.shape[0] < w else (sig.shape[0] - w) // s + 1
    idx = np.arange(n)[:, None] * s + np.arange(w)[None, :]
    win = sig[idx] if n else np.empty((0, w, sig.shape[1]))
    t0 = t[idx[:, 0]] if n else np.empty(0)
    return win, t0, t0 + cfg.window_s


def check_imu_chunk(accel_b, gyro_b) -> tuple[np.ndarray, np.ndarray]:
    """A chunk of uniform-clock samples as float arrays, checked: both of shape (n, 3), finite.
    The streaming estimators (P, the along-route dead reckoning, the online locator) share it."""
    accel_b = np.asarray(accel_b, float)
    gyro_b = np.asarray(gyro_b, float)
    if accel_b.shape != gyro_b.shape or accel_b.ndim != 2 or accel_b.shape[1] != 3:
        raise ValueError(f"accel_b and gyro_b must both have shape (n, 3) "
                         f"(got {accel_b.shape} and {gyro_b.shape})")
    if not (np.all(np.isfinite(accel_b)) and np.all(np.isfinite(gyro_b))):
        raise ValueError("IMU samples must be finite (found NaN or inf)")
    return accel_b, gyro_b


class StreamingPreprocessor:
    """P as samples arrive: push chunks of uniform-clock samples, get finished windows.

    Parameters
    ----------
    rate_in_hz : float
        Rate of the uniform input clock, Hz (at least :data:`MIN_RATE_HZ`).
    t0_s : float
        Time of the first input sample, s.
    config : PreprocessConfig, optional

    Feeding a recording in chunks of any size gives the same windows, to the last bit, as
    :func:`preprocess_uniform` on the whole of it.
    """

    def __init__(self, rate_in_hz: float, t0_s: float = 0.0, config: PreprocessConfig | None = None):
        _check_rate(float(rate_in_hz))
        self.config = config or PreprocessConfig()
        self.rate_in_hz = float(rate_in_hz)
        self.t0_s = float(t0_s)
        self._sos = _design(self.config, self.rate_in_hz)
        self._zi = None if self._sos is None else np.zeros((self._sos.shape[0], 2, 6))
        self._n_in = 0              # input samples seen
        self._last = None           # last filtered input sample (for interpolation)
        self._n_out = 0             # output samples made
        self._gravity = _GravityTracker(self.config)
        self._buffer = np.empty((0, 6))
        self._buffer_t = np.empty(0)
        self._n_windows = 0

    def _filter(self, x: np.ndarray) -> np.ndarray:
        if self._sos is None:
            return x
        if self._n_in == 0:
            # Start the filter in steady state on the first sample (no start-up transient).
            self._zi = signal.sosfilt_zi(self._sos)[:, :, None] * x[0][None, None, :]
        y, self._zi = signal.sosfilt(self._sos, x, axis=0, zi=self._zi)
        return y

    def push(self, accel_b, gyro_b) -> Preprocessed:
        """Add input samples (shape (n, 3) each, next on the uniform clock); returns the windows
        completed by them (possibly none)."""
        accel_b, gyro_b = check_imu_chunk(accel_b, gyro_b)
        cfg = self.config
        if accel_b.shape[0] == 0:
            return self._empty()
        y = self._filter(np.hstack([accel_b, gyro_b]))
        # Output times k / rate_out that fall within [previous last input, last input].
        dt_in = 1.0 / self.rate_in_hz
        first_in = self._n_in
        self._n_in += y.shape[0]
        last_pos = (self._n_in - 1)  # index of the last input sample
        k_hi = int(np.floor(last_pos * dt_in * cfg.rate_out_hz + 1e-9))
        ks = np.arange(self._n_out, k_hi + 1)
        if ks.size:
            pos = ks / cfg.rate_out_hz * self.rate_in_hz  # fractional input index
            ext = y if self._last is None else np.vstack([self._last[None], y])
            base = first_in if self._last is None else first_in - 1
            j = np.clip(np.floor(pos - base + 1e-9).astype(int), 0, ext.shape[0] - 1)
            frac = (pos - base) - j
            j1 = np.minimum(j + 1, ext.shape[0] - 1)
            out = ext[j] * (1.0 - frac[:, None]) + ext[j1] * frac[:, None]
            self._n_out = k_hi + 1
        else:
            out = np.empty((0, 6))
        self._last = y[-1].copy()
        t_out = self.t0_s + ks / cfg.rate_out_hz
        grav = self._gravity.update(out[:, :3], out[:, 3:]) if out.shape[0] else np.empty((0, 3))
        lev = _level(out[:, :3], out[:, 3:], grav) if out.shape[0] else np.empty((0, 6))
        self._buffer = np.vstack([self._buffer, lev])
        self._buffer_t = np.concatenate([self._buffer_t, t_out])
        win, t0, t1 = _windows(self._buffer, self._buffer_t, cfg)
        if win.shape[0]:
            drop = win.shape[0] * cfg.stride_samples
            self._buffer = self._buffer[drop:]
            self._buffer_t = self._buffer_t[drop:]
        return Preprocessed(win, t0, t1, t_out, lev, grav)

    def _empty(self) -> Preprocessed:
        w = self.config.window_samples
        return Preprocessed(np.empty((0, w, 6)), np.empty(0), np.empty(0), np.empty(0),
                            np.empty((0, 6)), np.empty((0, 3)))


def preprocess_uniform(time_s, accel_b, gyro_b, config: PreprocessConfig | None = None) -> Preprocessed:
    """P on samples already on one uniform clock.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Uniform sample times, s.
    accel_b : ndarray, shape (n, 3)
        Specific force in the phone frame, gravity included, m/s².
    gyro_b : ndarray, shape (n, 3)
        Angular rate in the phone frame, rad/s.
    config : PreprocessConfig, optional
    """
    cfg = config or PreprocessConfig()
    t = np.asarray(time_s, float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"time_s must be 1-D with at least 2 samples (got shape {t.shape})")
    rate = (t.size - 1) / (t[-1] - t[0])
    _check_rate(rate)
    if t[-1] - t[0] < cfg.window_s - 1.0 / cfg.rate_out_hz:
        raise ValueError(f"the recording lasts {t[-1] - t[0]:.2f} s, shorter than one "
                         f"{cfg.window_s:g} s window")
    sp = StreamingPreprocessor(rate, t[0], cfg)
    # One push over the whole recording: the streaming code path is the only code path.
    res = sp.push(accel_b, gyro_b)
    win, t0, t1 = _windows(res.signals, res.time_s, cfg)
    return Preprocessed(win, t0, t1, res.time_s, res.signals, res.gravity_b)


def preprocess(recording, config: PreprocessConfig | None = None, *,
               rate_in_hz: float | None = None) -> Preprocessed:
    """P on a recording (any object with ``aligned(rate_hz)`` and ``accel_time_s``).

    The two IMU streams are first put on one uniform clock at their own median rate (or
    ``rate_in_hz``), then :func:`preprocess_uniform` runs.
    """
    if rate_in_hz is None:
        rate_in_hz = float(1.0 / np.median(np.diff(recording.accel_time_s)))
    where = f" in {recording.source}" if getattr(recording, "source", None) else ""
    _check_rate(rate_in_hz, where)
    imu = recording.aligned(rate_in_hz)
    try:
        return preprocess_uniform(imu.time_s, imu.accel_b, imu.gyro_b, config)
    except ValueError as exc:
        raise ValueError(f"{exc}{where}") from None
