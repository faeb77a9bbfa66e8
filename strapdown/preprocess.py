"""The paper's preprocessing P (Or et al., section II-C), in a batch and a streaming form.

P takes accelerometer and gyroscope samples on one uniform clock and:

1. low-passes them at ``cutoff_hz`` (10 Hz; a causal Butterworth filter, so that a phone
   running P live and a training run over a whole recording produce the same numbers);
2. resamples to ``rate_out_hz`` (20 Hz) by linear interpolation of the filtered signal;
3. rotates to the level frame ``l`` (z along gravity) and subtracts gravity from z;
4. cuts windows of ``window_s`` (2 s) every ``stride_s`` (2 s): shape (n_windows, 40, 6),
   channels ``[ax, ay, az, wx, wy, wz]`` (m/s², rad/s) in the level frame.

The gravity direction is estimated causally, from quasi-static blocks of
``gravity_block_s`` (2 s) of the filtered signals: a block counts when its mean rotation rate
is below ``quasi_static_gyro_tol`` and the norm of its mean specific force is within
``quasi_static_accel_tol`` of gravity's norm, a low quantile of the norms of the quietest
such blocks (:func:`gravity_norm`: stops, smooth cruising). A horizontal acceleration adds to
a block's norm, and the median of all the norms is not gravity's where a drive spends its
straights setting off (simulated car-quick drive d005, seed 5: it let blocks accelerating at
1.3-1.6 m/s² in, and the estimate drifted up to 7.5° from the gravity of the drive's stops;
at 10 Hz it found a remount that never happened). A low quantile of all the norms is no
better: the block means' own noise puts it below gravity, and the stops fail the test. The
gravity estimate's mean drift from the stops' gravity, median of all norms -> this: 16
car-quick drives (seed 5) 2.5 -> 0.55°, 10 car drives 0.51 -> 0.34°, 12 scooter drives
0.67 -> 0.64°. Block means, not samples:
the mean of a block is linear in the vibration, so vibration does not bias it, while a
test on each sample's norm lets through the samples whose vibration points one way (the
estimate came out 1.2 % long under 0.5 m/s² of vibration). The norm test is second order
in a horizontal acceleration, so it is tight (0.03 m/s² lets through at most 0.77 m/s²,
4.5°, and those average out between accelerating and braking), and a block more than
``remount_angle_deg`` away from the estimate is left out (first order). The estimate
forgets with the time constant ``gravity_memory_s``, and a phone that moves in its holder
is caught when ``REMOUNT_BLOCKS`` successive quasi-static blocks (blocks that fail the tests
in between do not count) agree with each other and not with the estimate: the estimate
restarts from them. The move happened between the end of the last block that agreed with the
old estimate (:attr:`Preprocessed.remounts_s`) and the end of the first block of the run
(:attr:`Preprocessed.settled_s`); with few quasi-static blocks (a drive of set-offs and
turns) the two may lie many seconds apart.

The level frame is the smallest rotation of the gravity estimate onto the phone axis
nearest to the first quasi-static block (of the recording, or since the last remount;
before it, nearest to the running mean of the samples), followed by the quarter
turn that takes that axis to z (:func:`strapdown.rotations.level_rotation`): continuous
while the estimate moves, and singular in no phone orientation. The estimate at a time uses
only samples up to that time; both forms share it, which is why they agree to the last bit.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import signal

from .rotations import level_rotation, nearest_axis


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
    gravity_block_s: float = 2.0          # s, the blocks of the gravity estimate
    quasi_static_accel_tol: float = 0.03  # m/s², |‖mean f‖ − low quantile| for a quasi-static block
    quasi_static_gyro_tol: float = 0.05   # rad/s, ‖mean ω‖ for a quasi-static block
    gravity_memory_s: float = 300.0       # s, time constant of the estimate's forgetting
    remount_angle_deg: float = 8.0        # deg, a block this far from the estimate is left out

    def __post_init__(self):
        for name in ("cutoff_hz", "rate_out_hz", "window_s", "stride_s", "gravity_block_s",
                     "quasi_static_accel_tol", "quasi_static_gyro_tol", "gravity_memory_s",
                     "remount_angle_deg"):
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
        b = self.gravity_block_s * self.rate_out_hz
        if abs(b - round(b)) > 1e-9 or round(b) < 2:
            raise ValueError(f"gravity_block_s * rate_out_hz must be a whole number of samples >= 2 "
                             f"(got {b!r})")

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
    remounts_s: np.ndarray = np.zeros(0)  #: times the phone was found to have moved in its holder, s
    #: for each of ``remounts_s``, when the phone surely lay in its new attitude: the end of the
    #: first block that showed it. The move happened between the two times, s
    settled_s: np.ndarray = np.zeros(0)


def _check_rate(rate_hz: float, where: str = "") -> None:
    if not np.isfinite(rate_hz) or rate_hz < MIN_RATE_HZ * (1.0 - 1e-6):
        raise ValueError(
            f"sampling rate {rate_hz:.3g} Hz is too low for P{where}: at least {MIN_RATE_HZ:g} Hz "
            f"is needed (phones give 100 to 420 Hz)")


def _design(cfg: PreprocessConfig, rate_in_hz: float):
    if cfg.cutoff_hz >= 0.5 * rate_in_hz * 0.98:
        return None  # the input is already band-limited below the cut-off
    return signal.butter(cfg.filter_order, cfg.cutoff_hz, btype="low", fs=rate_in_hz, output="sos")


#: successive quasi-static blocks, agreeing with each other within ``REMOUNT_SPREAD_DEG`` and
#: all more than ``remount_angle_deg`` from the estimate, that say the phone has moved
REMOUNT_BLOCKS = 5
#: a block whose mean specific force is further than this share from standard gravity is
#: not quasi-static, whatever its neighbours (a phone being handled; phone accelerometers'
#: scale errors are a few per cent)
GRAVITY_RANGE = 0.15
STANDARD_G = 9.80665
#: a block's norm is compared with a low quantile (``QUIET_NORM_QUANTILE``) of the norms of the
#: quietest blocks without rotation
#: (module docstring): those whose vibration (RMS about the block's mean) is at most
#: ``QUIET_FACTOR`` times the ``QUIET_QUANTILE`` of theirs plus ``QUIET_MARGIN_MPS2``. A
#: stop shakes far less than any driving (simulated car-quick drive d000 through P: 0.005
#: m/s² against 0.06-0.2 m/s² while moving), but may be a few blocks in a hundred, so a
#: share of the quietest blocks would take set-offs in; a drive with no stop keeps its
#: smoothest cruising
QUIET_QUANTILE = 5.0
QUIET_FACTOR = 2.0
QUIET_MARGIN_MPS2 = 0.02
#: ... and of their norms this percentile: a steady acceleration is as quiet as a stop where
#: the signal is smooth (a logger's low-pass), and only adds to the norm
QUIET_NORM_QUANTILE = 25.0


def gravity_norm(norms, spreads) -> float:
    """The norm that gravity has in this recording's blocks: the ``QUIET_NORM_QUANTILE``
    percentile of the norms of its quietest blocks (see :data:`QUIET_QUANTILE`; ``spreads``, in
    the order of ``norms``, is each block's vibration)."""
    n, v = np.asarray(norms, float), np.asarray(spreads, float)
    return float(np.percentile(n[v <= QUIET_FACTOR * np.percentile(v, QUIET_QUANTILE) + QUIET_MARGIN_MPS2],
                               QUIET_NORM_QUANTILE))


#: successive quasi-static blocks ... agreeing with each other within this angle, deg
REMOUNT_SPREAD_DEG = 6.0
#: ... found within this time of each other; the remount is placed after the last block that
#: agreed with the old estimate, at most this long before the run began (so it is found at
#: most twice this long after the move)
REMOUNT_WITHIN_S = 120.0


def _angle_deg(a, b) -> float:
    c = float(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


class _GravityTracker:
    """Causal gravity estimate from quasi-static blocks, with forgetting and remounts (see
    the module docstring). Fed filtered output-rate samples in any chunks."""

    _N_NORMS = 1000   # norms of blocks without rotation kept for the running quantile

    def __init__(self, cfg: PreprocessConfig):
        self.cfg = cfg
        self.block = int(round(cfg.gravity_block_s * cfg.rate_out_hz))
        self.decay = float(np.exp(-cfg.gravity_block_s / cfg.gravity_memory_s))
        self.part, self.k = np.empty((0, 6)), 0   # the block being filled (accel, gyro)
        self.n_all, self.all_sum = 0, np.zeros(3)
        self.vec, self.weight = np.zeros(3), 0.0
        self.norms: deque = deque(maxlen=self._N_NORMS)
        self.spreads: deque = deque(maxlen=self._N_NORMS)   # the same blocks' vibration (RMS about their mean)
        self.candidates: list[tuple[int, np.ndarray]] = []   # (block index, mean)
        self.axis: int | None = None
        self.n_blocks = 0
        #: for each remount found, the index of the first block after the last one that agreed
        #: with the old estimate, at most ``REMOUNT_WITHIN_S`` before the run that found it
        #: (its start is the remount's time: the move happened after it)
        self.remount_blocks: list[int] = []
        #: ... and the index of the first block of the run that found it (in the new attitude)
        self.settled_blocks: list[int] = []
        self.last_agreed = -1

    def estimate(self) -> np.ndarray:
        return self.vec / self.weight if self.weight > 0 else self.all_sum / max(self.n_all, 1)

    def _end_block(self) -> None:
        cfg = self.cfg
        tot = np.cumsum(self.part, axis=0)[-1]
        self.all_sum = self.all_sum + tot[:3]
        self.n_all += self.k
        m, wm = tot[:3] / self.k, float(np.linalg.norm(tot[3:] / self.k))
        spread = float(np.sqrt(np.mean(np.sum((self.part[:, :3] - m) ** 2, axis=1))))
        self.part, self.k = np.empty((0, 6)), 0
        self.n_blocks += 1
        self.vec *= self.decay
        self.weight *= self.decay
        if wm >= cfg.quasi_static_gyro_tol or abs(np.linalg.norm(m) - STANDARD_G) > GRAVITY_RANGE * STANDARD_G:
            return
        self.norms.append(float(np.linalg.norm(m)))
        self.spreads.append(spread)
        if abs(self.norms[-1] - gravity_norm(self.norms, self.spreads)) >= cfg.quasi_static_accel_tol:
            return
        if self.weight == 0 or _angle_deg(m, self.vec) <= cfg.remount_angle_deg:
            if self.weight == 0:     # the first quasi-static block fixes the level frame's axis
                self.axis = nearest_axis(m)
            self.vec += m
            self.weight += 1.0
            self.candidates = []
            self.last_agreed = self.n_blocks - 1
            return
        # a run of blocks that agree with each other, all found within REMOUNT_WITHIN_S
        self.candidates.append((self.n_blocks - 1, m))
        c = self.candidates[-REMOUNT_BLOCKS:]
        span_s = (c[-1][0] - c[0][0] + 1) * cfg.gravity_block_s
        mean = np.sum([x for _, x in c], axis=0)
        if len(c) == REMOUNT_BLOCKS and span_s <= REMOUNT_WITHIN_S and \
                all(_angle_deg(x, mean) <= REMOUNT_SPREAD_DEG for _, x in c):
            self.vec, self.weight = mean, float(REMOUNT_BLOCKS)
            self.axis = nearest_axis(mean)
            self.candidates = []
            self.remount_blocks.append(max(self.last_agreed + 1, c[0][0] - int(REMOUNT_WITHIN_S / cfg.gravity_block_s)))
            self.settled_blocks.append(c[0][0])
            self.last_agreed = self.n_blocks - 1

    def update(self, accel: np.ndarray, gyro: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Feed filtered output-rate samples; returns the estimate in use at each, shape
        (n, 3), and the level frame's reference axis (:func:`nearest_axis`), shape (n,).

        Sums run over the block's samples in order, whatever the chunks, so that any
        chunking gives the same numbers to the last bit."""
        n = accel.shape[0]
        grav, axis = np.empty((n, 3)), np.empty(n, int)
        i = 0
        while i < n:
            j = min(n, i + self.block - self.k)
            k0 = self.k
            self.part = np.vstack([self.part, np.hstack([accel[i:j], gyro[i:j]])])
            self.k = self.part.shape[0]
            if self.weight > 0:
                grav[i:j] = self.estimate()
            else:   # no quasi-static block yet: the mean of every sample so far
                c = np.cumsum(self.part[:, :3], axis=0)[k0:]
                grav[i:j] = (self.all_sum + c) / (self.n_all + np.arange(k0 + 1, self.k + 1))[:, None]
            if self.weight == 0:     # no quasi-static block yet: the axis follows the estimate
                self.axis = nearest_axis(grav[i])
            axis[i:j] = self.axis
            if self.k == self.block:
                self._end_block()
            i = j
        return grav, axis


def estimate_gravity(accel_b, gyro_b, config: PreprocessConfig | None = None, *,
                     rate_hz: float, mean_of: str = "quasi-static") -> np.ndarray:
    """Whole-recording gravity estimate in the phone frame, m/s², shape (3,), from blocks of
    ``gravity_block_s``; for offline use. ``accel_b``, ``gyro_b``: shape (n, 3), at ``rate_hz``.

    ``mean_of`` says which blocks:

    - ``'quasi-static'``: those that pass the tests of the module docstring (against the
      gravity's norm of :func:`gravity_norm` over the recording's blocks without rotation),
      without those more than
      ``remount_angle_deg`` from a first mean of them: the tilt, as P levels by it;
    - ``'straights'``: every block without rotation (``quasi_static_gyro_tol``), whatever its
      acceleration: what a dead reckoning along the vehicle's axis wants. There the
      vehicle's forward acceleration averages to its speed change over the time, which is
      small, so the gravity that leaks into the forward axis cancels over the drive instead
      of adding up to a speed drift (on the five real Győr exports the along-route distance
      ended 1.8 / 23 / -7.5 / 12 / 0 % off its GNSS distance with these blocks, 2.3 / 49 /
      -8.8 / 18 / 0.6 % with the quasi-static ones, when their norm test was against the
      median of all the norms: a tenth of a degree of pitch is 0.02 m/s²
      of forward drift).

    A phone that moved in its holder has two gravities: split the recording at
    :attr:`Preprocessed.remounts_s` first.
    """
    if mean_of not in ("quasi-static", "straights"):
        raise ValueError(f"mean_of must be 'quasi-static' or 'straights' (got {mean_of!r})")
    cfg = config or PreprocessConfig()
    accel_b = np.asarray(accel_b, float)
    gyro_b = np.asarray(gyro_b, float)
    b = max(1, int(round(cfg.gravity_block_s * rate_hz)))
    nb = accel_b.shape[0] // b
    if nb < 1:
        return accel_b.mean(axis=0)
    m = accel_b[:nb * b].reshape(nb, b, 3).mean(axis=1)
    wm = np.linalg.norm(gyro_b[:nb * b].reshape(nb, b, 3).mean(axis=1), axis=1)
    norm = np.linalg.norm(m, axis=1)
    still = wm < cfg.quasi_static_gyro_tol
    if not still.any():
        return m.mean(axis=0)
    if mean_of == "straights":
        return m[still].mean(axis=0)
    spread = np.sqrt(np.mean(np.sum((accel_b[:nb * b].reshape(nb, b, 3) - m[:, None, :]) ** 2, axis=2), axis=1))
    ok = still & (np.abs(norm - gravity_norm(norm[still], spread[still])) < cfg.quasi_static_accel_tol)
    if not ok.any():
        return m[still].mean(axis=0)
    first = m[ok].mean(axis=0)
    u = first / np.linalg.norm(first)
    near = ok & (m @ u > norm * np.cos(np.radians(cfg.remount_angle_deg)))
    return m[near].mean(axis=0) if near.any() else first


def _level(accel_b, gyro_b, grav_b, axis):
    """Rotate each sample into the level frame of its gravity estimate (with the reference
    axis of :func:`strapdown.rotations.level_rotation`); subtract |g| from z."""
    out = np.empty((accel_b.shape[0], 6))
    for k in np.unique(axis):
        sel = axis == k
        mat = level_rotation(grav_b[sel], int(k))
        out[sel, :3] = np.einsum("nij,nj->ni", mat, accel_b[sel])
        out[sel, 3:] = np.einsum("nij,nj->ni", mat, gyro_b[sel])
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
        n_remounts = len(self._gravity.remount_blocks)
        if out.shape[0]:
            grav, axis = self._gravity.update(out[:, :3], out[:, 3:])
            lev = _level(out[:, :3], out[:, 3:], grav, axis)
        else:
            grav, lev = np.empty((0, 3)), np.empty((0, 6))
        blk = self._gravity.block / cfg.rate_out_hz
        remounts = self.t0_s + blk * np.asarray(self._gravity.remount_blocks[n_remounts:], float)
        settled = self.t0_s + blk * (np.asarray(self._gravity.settled_blocks[n_remounts:], float) + 1.0)
        self._buffer = np.vstack([self._buffer, lev])
        self._buffer_t = np.concatenate([self._buffer_t, t_out])
        win, t0, t1 = _windows(self._buffer, self._buffer_t, cfg)
        if win.shape[0]:
            drop = win.shape[0] * cfg.stride_samples
            self._buffer = self._buffer[drop:]
            self._buffer_t = self._buffer_t[drop:]
        return Preprocessed(win, t0, t1, t_out, lev, grav, remounts, settled)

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
    return Preprocessed(win, t0, t1, res.time_s, res.signals, res.gravity_b, res.remounts_s, res.settled_s)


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
