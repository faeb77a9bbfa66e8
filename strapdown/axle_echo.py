"""Speed from the axle echo: the rear wheels meet the road the front wheels met, ``L / v`` later.

A road vehicle's rear axle follows its front axle over the same bumps, so the vertical
vibration a phone feels carries an echo of itself after ``tau = L / v`` (``L`` the wheelbase,
``v`` the speed); its autocorrelation has a peak at that lag. This is the wheelbase
filtering of road-profile work (the front-to-rear time delay of Heath 1987 and of every
quarter- to half-car model of road excitation), read backwards: given the lag, it measures
``v / L``. The wheelbase is a state of the speed filter (:class:`SpeedFilter` with a
``wheelbase_prior``), so that turns (whose non-holonomic speed is absolute) and stops
calibrate it, and the echo then holds the speed on long straights where the accelerometer
bias would otherwise carry it away.

The peak is not always the echo: the body's and the wheels' own resonances, the road's own
periodicities (joints at fixed spacing) and noise make other peaks. The filter therefore
searches only the lags its prediction allows (``v ± 3 sigma``, at most a factor
:data:`SEARCH_FACTOR` either way), takes the highest local maximum there if it is at
least :data:`MIN_PEAK` (normalised autocorrelation), and treats the reading as one of
several overlapping windows (its variance inflated by the overlap). Where the speed is
unknown (a recording that starts while driving: sd above :data:`BROAD_SD_MPS`) it searches
the whole range of :data:`SPEED_RANGE_MPS` with the higher threshold :data:`MIN_PEAK_BROAD`,
but not over a window in which the vehicle may have stood: where the stationary detector's
test passed (before its run-length rule; ``quiet`` of
:meth:`strapdown.speed_filter.SpeedFilter.echo_update`). A standing engine's firing tone
(22-28 Hz at idle) puts autocorrelation peaks of 0.5-0.8 at every multiple of its period, and
the highest is taken for the echo. Simulated ``car-quick`` drive d000 stood 3 s at its start,
too short for the run-length rule, so no stop was seen and the speed stayed unknown; the
reading over that window said 14 m/s at 1 m/s, and the speed ran 12 m/s high for 30 s. On the
first eight ``car-quick`` drives, 267 of the 351 broad readings more than 15 % off the true
speed were taken while the car stood. The front end's speed RMS error against the truth, each
drive with its own wheelbase (as one training drive gives it), on d000 / d001 / d012 went
4.04 / 3.92 / 3.50 -> 0.66 / 1.12 / 2.79 m/s (0.80 / 2.48 / 2.81 without the echo), over the
16 drives 1.54 -> 1.11 m/s on average (1.24 without); the five real exports, which start
moving, read the same to the last digit (``python -m fusion.benchmark real-dr``).
A speed that is only uncertain is not unknown: with 5 m/s as the bound, the real export
rsq_q1-00, after a long straight at 20 m/s (sd 5.1 m/s, its echo at 0.12 s, under
:data:`MIN_LAG_S`), took a body resonance's peak at 0.42 s for the echo and read 5.5 m/s for a
minute (its front end's speed RMS error 4.0 m/s against GNSS; 2.1 m/s with 10 m/s).

On the five real Győr exports (iPhone, 100 Hz; ``python -m fusion.benchmark real-dr``, the
``axle echo`` rows) the echo makes the speed and the distance closer to GNSS; below
:data:`MIN_RATE_HZ` the lag cannot be resolved (at 30 m/s and 2.6 m it is 87 ms) and nothing
is measured.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ["AxleEcho", "MIN_RATE_HZ", "CAR_WHEELBASE_M"]

#: band of the vertical specific force whose autocorrelation is taken, Hz (capped at 0.45 fs)
BAND_HZ = (3.0, 30.0)
#: autocorrelation window and the time between readings, s
WINDOW_S = 4.0
EVERY_S = 1.0
#: the lowest input rate at which the echo is measured, Hz
MIN_RATE_HZ = 50.0
#: the largest lag searched, s (2.9 m at 3 m/s), and the smallest: shorter lags fall among
#: the wheels' own resonance (wheel hop, 10-15 Hz: a period of 67-100 ms), whose
#: autocorrelation peaks are taken for the echo (the real export rsq_q1-00 at 17-25 m/s read
#: 3.4 m/s too fast for a minute with 0.1 s allowed)
MAX_LAG_S = 1.0
MIN_LAG_S = 0.14
#: a passenger car's wheelbase, m: mean and sd of the prior (small cars 2.3-2.5, saloons
#: 2.6-2.9, large ones 3.0)
CAR_WHEELBASE_M = (2.65, 0.25)
#: the search around the predicted speed, and the thresholds on the peak
SEARCH_FACTOR = 1.3
MIN_PEAK = 0.2
MIN_PEAK_BROAD = 0.3
BROAD_SD_MPS = 10.0
SPEED_RANGE_MPS = (4.0, 40.0)
#: the reading's relative sd (of 1 / lag), and the factor for the overlap of successive
#: windows (WINDOW_S / EVERY_S windows share each sample)
REL_SD = 0.15
OVERLAP = WINDOW_S / EVERY_S
#: below this predicted speed nothing is measured (the lag leaves the searched range)
MIN_SPEED_MPS = 4.0
#: a reading whose innovation exceeds this many sigmas is refused (a wrong peak), except where
#: the speed is unknown
GATE_SIGMA = 3.0


class AxleEcho:
    """Autocorrelations of the band-passed vertical force, as samples arrive.

    ``push`` takes the vehicle-frame vertical specific force (gravity removed), on the input's
    uniform clock, and returns the readings that became complete: ``(global index of the
    window's last sample, autocorrelation at lags 0 .. max_lag)``. A reading is due at every
    global index ``g`` with ``g % step == 0`` and ``(g // step) % every == 0`` (``step`` the
    speed filter's decimation), so that a batch run and any chunking of the same samples give
    the same readings (the band-pass state is carried across chunks).
    """

    def __init__(self, rate_hz: float, step: int):
        self.rate_hz = float(rate_hz)
        self.enabled = self.rate_hz >= MIN_RATE_HZ
        self.step = int(step)
        self.every = max(1, int(round(EVERY_S * self.rate_hz / self.step)))
        self.window = int(round(WINDOW_S * self.rate_hz))
        self.max_lag = min(int(round(MAX_LAG_S * self.rate_hz)), self.window - 3)
        hi = min(BAND_HZ[1], 0.45 * self.rate_hz)
        self._sos = signal.butter(4, [BAND_HZ[0], hi], btype="band", fs=self.rate_hz, output="sos")
        self._zi = None         # the band-pass state, started from the first sample (no step)
        self._buf = np.zeros(0)
        self._buf0 = 0          # global index of _buf[0]
        self._n = 0

    def push(self, z) -> list:
        if not self.enabled:
            return []
        z = np.asarray(z, float)
        if z.size == 0:
            return []
        if self._zi is None:
            self._zi = signal.sosfilt_zi(self._sos) * z[0]
        zb, self._zi = signal.sosfilt(self._sos, z, zi=self._zi)
        self._buf = np.concatenate([self._buf, zb])
        g = self._n + np.arange(z.size)
        self._n += z.size
        due = g[(g % self.step == 0) & ((g // self.step) % self.every == 0) & (g >= self.window - 1)]
        out = [(int(k), self._autocorr(k)) for k in due]
        keep = max(self._n - self.window, 0)
        if keep > self._buf0:
            self._buf = self._buf[keep - self._buf0:]
            self._buf0 = keep
        return out

    def _autocorr(self, k: int) -> np.ndarray:
        x = self._buf[k - self.window + 1 - self._buf0:k + 1 - self._buf0]
        x = x - x.mean()
        nfft = 1 << int(np.ceil(np.log2(2 * x.size)))
        spec = np.fft.rfft(x, nfft)
        ac = np.fft.irfft(spec * np.conj(spec), nfft)[:self.max_lag + 1]
        return ac / ac[0] if ac[0] > 0 else np.zeros_like(ac)


def _ceil(x: float) -> int:
    """``ceil`` that does not round 14.000000000000002 up to 15."""
    return int(np.ceil(x - 1e-9))


def echo_reading(ac: np.ndarray, rate_hz: float, v_pred: float, v_sd: float,
                 l_mean: float, l_sd: float):
    """The echo's rate ``1 / lag`` (Hz) in the lags the prediction allows, or None: None
    also where the predicted lag is shorter than :data:`MIN_LAG_S` (too fast for the echo to
    stand apart from the wheel hop) and where the highest peak sits on the search's edge."""
    broad = v_sd > BROAD_SD_MPS
    if broad:
        v_lo, v_hi = SPEED_RANGE_MPS
        floor = MIN_PEAK_BROAD
    else:
        if v_pred < MIN_SPEED_MPS or l_mean / v_pred < MIN_LAG_S:
            return None
        v_lo = max(SPEED_RANGE_MPS[0] * 0.75, v_pred - 3 * v_sd, v_pred / SEARCH_FACTOR)
        v_hi = min(SPEED_RANGE_MPS[1] * 1.25, v_pred + 3 * v_sd, v_pred * SEARCH_FACTOR)
        floor = MIN_PEAK
    l_lo, l_hi = max(l_mean - 2 * l_sd, 0.3), l_mean + 2 * l_sd
    lo = max(2, int(np.floor(l_lo / v_hi * rate_hz)), _ceil(MIN_LAG_S * rate_hz))
    hi = min(ac.size - 2, _ceil(l_hi / v_lo * rate_hz))
    if hi - lo < 2:
        return None
    a = ac[lo - 1:hi + 2]
    peaks = np.flatnonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:])) + 1
    if peaks.size == 0:
        return None
    p = peaks[np.argmax(a[peaks])]
    # the echo must lie where this speed and wheelbase put it, not at the search's edge (the
    # lower edge always: below it lies the wheel hop)
    if a[p] < floor or p == 1 or (p == a.size - 2 and not broad):
        return None
    den = a[p - 1] - 2 * a[p] + a[p + 1]
    d = 0.5 * (a[p - 1] - a[p + 1]) / den if den < 0 else 0.0
    lag = (lo - 1 + p + d) / rate_hz
    return 1.0 / lag if lag > 0 else None


def wheelbase_from_reference(time_s, vertical, speed_ref_mps, *, decimate_hz: float = 20.0,
                             search_m: tuple = (1.6, 3.6), bandwidth_m: float = 0.05):
    """The wheelbase that makes the axle echo agree with a reference speed (GNSS).

    For every echo reading of :class:`AxleEcho` while the reference speed is at least
    :data:`MIN_SPEED_MPS` (and slow enough for a lag of :data:`MIN_LAG_S`), the highest autocorrelation peak (at least :data:`MIN_PEAK`) among the
    lags ``search_m / v`` gives one wheelbase ``v * lag``; the answer is the mode of their
    distribution (a Gaussian kernel of ``bandwidth_m``), which ignores the readings that caught
    a resonance instead of the echo. Returns ``(mean, sd, n)`` (sd from the readings within
    0.15 m of the mode, over the square root of their number, plus 0.02 m), or None when fewer
    than 20 readings are usable or the rate is below :data:`MIN_RATE_HZ`.

    ``time_s``, ``vertical`` (the vertical specific force on a uniform clock) and
    ``speed_ref_mps`` (the reference speed at those times) have shape (n,).
    """
    t = np.asarray(time_s, float)
    fs = (t.size - 1) / (t[-1] - t[0]) if t.size > 1 else 0.0
    step = max(1, int(round(fs / decimate_hz))) if fs > 0 else 1
    echo = AxleEcho(fs, step) if fs > 0 else None
    if echo is None or not echo.enabled:
        return None
    v_ref = np.asarray(speed_ref_mps, float)
    values = []
    for k, ac in echo.push(vertical):
        v = float(np.mean(v_ref[max(0, k - echo.window + 1):k + 1]))
        if not np.isfinite(v) or v < MIN_SPEED_MPS:
            continue
        if 0.5 * (search_m[0] + search_m[1]) / v < MIN_LAG_S:
            continue        # too fast: the echo's lag lies among the wheel hop's
        lo = max(2, int(np.floor(search_m[0] / v * fs)), _ceil(MIN_LAG_S * fs))
        hi = min(ac.size - 2, _ceil(search_m[1] / v * fs))
        if hi - lo < 2:
            continue
        a = ac[lo - 1:hi + 2]
        peaks = np.flatnonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:])) + 1
        if peaks.size == 0:
            continue
        p = peaks[np.argmax(a[peaks])]
        if a[p] < MIN_PEAK:
            continue
        den = a[p - 1] - 2 * a[p] + a[p + 1]
        d = 0.5 * (a[p - 1] - a[p + 1]) / den if den < 0 else 0.0
        values.append(v * (lo - 1 + p + d) / fs)
    values = np.asarray(values)
    if values.size < 20:
        return None
    grid = np.arange(search_m[0], search_m[1], 0.005)
    dens = np.exp(-0.5 * ((grid[:, None] - values[None, :]) / bandwidth_m) ** 2).sum(axis=1)
    mode = float(grid[np.argmax(dens)])
    near = values[np.abs(values - mode) < 0.15]
    mean = float(np.mean(near))
    sd = float(np.std(near) / np.sqrt(max(near.size, 1)) + 0.02)
    return mean, sd, int(values.size)
