"""Recordings: a phone's accelerometer and gyroscope on their own clocks, and GNSS when there is one.

Units follow the project convention stated in :mod:`strapdown`: times in seconds from the
experiment start, specific force in m/s² (gravity included, as the phone's accelerometer
reports it), angular rate in rad/s, both in the phone's body frame ``b``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

__all__ = ["GnssTrack", "Recording", "AlignedImu", "MAX_ALIGNED_SAMPLES", "degrade"]

#: the most samples :meth:`Recording.aligned` makes: 24 h at 1 kHz (about 2 GB of arrays)
MAX_ALIGNED_SAMPLES = 24 * 3600 * 1000


def _as_times(name: str, t, source: str | None) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    where = f" in {source}" if source else ""
    if t.ndim != 1:
        raise ValueError(f"{name} must be 1-D (got shape {t.shape}){where}")
    if not np.all(np.isfinite(t)):
        bad = int(np.flatnonzero(~np.isfinite(t))[0])
        raise ValueError(f"{name} holds a non-finite time at sample {bad}{where}")
    if t.size > 1:
        d = np.diff(t)
        if np.any(d <= 0):
            i = int(np.flatnonzero(d <= 0)[0])
            raise ValueError(
                f"{name} does not increase: sample {i + 1} at {float(t[i + 1])!r} s follows "
                f"{float(t[i])!r} s{where} (time running backwards or repeated)"
            )
    return t


def _as_xyz(name: str, x, n: int, source: str | None) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    where = f" in {source}" if source else ""
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n_samples, 3) (got {x.shape}){where}")
    if x.shape[0] != n:
        raise ValueError(f"{name} has {x.shape[0]} samples but its clock has {n}{where}")
    return x


@dataclass(frozen=True, eq=False)
class GnssTrack:
    """A GNSS track as a phone reports it, one row per fix; missing values are NaN.

    Attributes
    ----------
    time_s : ndarray, shape (n_fixes,)
        Fix times, s from the experiment start, strictly increasing.
    lat_deg, lon_deg : ndarray, shape (n_fixes,)
        Geodetic latitude and longitude (WGS-84), degrees.
    height_m : ndarray, shape (n_fixes,)
        Ellipsoidal or MSL height as the phone reports it, m.
    speed_mps : ndarray, shape (n_fixes,)
        Ground speed, m/s (NaN where the phone reports none, ``-1`` in phyphox).
    heading_deg : ndarray, shape (n_fixes,)
        Course over ground, degrees clockwise from north (NaN where invalid).
    h_accuracy_m : ndarray, shape (n_fixes,)
        The phone's own horizontal accuracy estimate, m.
    v_accuracy_m : ndarray, shape (n_fixes,)
        The phone's vertical accuracy estimate, m.
    """

    time_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    height_m: np.ndarray
    speed_mps: np.ndarray
    heading_deg: np.ndarray
    h_accuracy_m: np.ndarray
    v_accuracy_m: np.ndarray
    source: str | None = None

    def __post_init__(self):
        t = _as_times("GNSS time", self.time_s, self.source)
        object.__setattr__(self, "time_s", t)
        for name in ("lat_deg", "lon_deg", "height_m", "speed_mps", "heading_deg",
                     "h_accuracy_m", "v_accuracy_m"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != t.shape:
                raise ValueError(
                    f"GNSS {name} has shape {v.shape} but GNSS time has {t.shape}"
                    + (f" in {self.source}" if self.source else "")
                )
            object.__setattr__(self, name, v)

    def __len__(self) -> int:
        return int(self.time_s.size)

    def valid(self) -> np.ndarray:
        """Boolean mask of fixes with a finite latitude and longitude."""
        return np.isfinite(self.lat_deg) & np.isfinite(self.lon_deg)


class AlignedImu(NamedTuple):
    """Accelerometer and gyroscope on one uniform clock."""

    time_s: np.ndarray  #: shape (n,), s
    accel_b: np.ndarray  #: shape (n, 3), specific force with gravity, m/s²
    gyro_b: np.ndarray  #: shape (n, 3), angular rate, rad/s
    rate_hz: float


#: a stream is low-passed before :meth:`Recording.aligned` resamples it when its own rate
#: is above the new one by more than this factor
ANTIALIAS_ABOVE = 1.05
#: ... at this fraction of the new rate (0.5 would be its Nyquist frequency)
ANTIALIAS_FRAC = 0.4
#: ... over the span asked for and this many new-rate samples either side (the filter's
#: response has died out well within them)
ANTIALIAS_PAD = 50


def _resampled(t_src, x, t_new, rate_new: float, antialias: bool, where: str = "") -> np.ndarray:
    """``x`` (sampled at ``t_src``) at ``t_new``; low-passed first where its rate drops."""
    from scipy import signal

    n = t_src.size
    # the stream's own rate: the median step, as for Recording.accel_rate_hz (a pause would
    # pull a mean rate down, and the uniform clock below would then alias)
    step = float(np.median(np.diff(t_src))) if n > 1 else 0.0
    fs = 1.0 / step if step > 0 else 0.0
    if antialias and fs > ANTIALIAS_ABOVE * rate_new and n > 30:
        # only the span asked for, with room for the filter to settle at both ends
        pad = ANTIALIAS_PAD / rate_new
        a, b = max(t_src[0], t_new[0] - pad), min(t_src[-1], t_new[-1] + pad)
        nu = int(np.floor((b - a) * fs)) + 1
        if nu > MAX_ALIGNED_SAMPLES:
            raise ValueError(f"filtering {b - a:.3g} s at {fs:.0f} Hz would make {nu} samples "
                             f"(at most {MAX_ALIGNED_SAMPLES}); the clock spans more than any drive{where}")
        tu = a + np.arange(nu) / fs
        xu = np.column_stack([np.interp(tu, t_src, x[:, k]) for k in range(x.shape[1])])
        sos = signal.butter(4, ANTIALIAS_FRAC * rate_new, fs=fs, output="sos")
        xu = signal.sosfiltfilt(sos, xu, axis=0)
        t_src, x = tu, xu
    return np.column_stack([np.interp(t_new, t_src, x[:, k]) for k in range(x.shape[1])])


@dataclass(frozen=True, eq=False)
class Recording:
    """One drive as recorded by a phone.

    Attributes
    ----------
    accel_time_s : ndarray, shape (n_accel,)
        Accelerometer sample times, s from the experiment start (may start slightly below 0).
    accel_b : ndarray, shape (n_accel, 3)
        Specific force in the phone frame, gravity included, m/s².
    gyro_time_s : ndarray, shape (n_gyro,)
        Gyroscope sample times on the gyroscope's own clock, s.
    gyro_b : ndarray, shape (n_gyro, 3)
        Angular rate in the phone frame, rad/s.
    gnss : GnssTrack or None
        The GNSS track, when the recording has one.
    device : dict
        Metadata such as ``deviceModel``; free-form strings.
    start_unix_s : float or None
        Absolute time of the experiment start (Unix seconds), from ``meta/time.csv``.
    pauses : tuple of (float, float)
        Experiment-time intervals during which the experiment was paused.
    source : str or None
        Where the recording came from (a path), for messages.
    """

    accel_time_s: np.ndarray
    accel_b: np.ndarray
    gyro_time_s: np.ndarray
    gyro_b: np.ndarray
    gnss: GnssTrack | None = None
    device: dict = field(default_factory=dict)
    start_unix_s: float | None = None
    pauses: tuple = ()
    source: str | None = None

    def __post_init__(self):
        ta = _as_times("accelerometer time", self.accel_time_s, self.source)
        tg = _as_times("gyroscope time", self.gyro_time_s, self.source)
        object.__setattr__(self, "accel_time_s", ta)
        object.__setattr__(self, "gyro_time_s", tg)
        object.__setattr__(self, "accel_b", _as_xyz("accel_b", self.accel_b, ta.size, self.source))
        object.__setattr__(self, "gyro_b", _as_xyz("gyro_b", self.gyro_b, tg.size, self.source))
        if ta.size < 2 or tg.size < 2:
            raise ValueError(
                f"a recording needs at least 2 samples per IMU stream (got {ta.size} accelerometer "
                f"and {tg.size} gyroscope samples)" + (f" in {self.source}" if self.source else "")
            )
        if self.gnss is not None and not isinstance(self.gnss, GnssTrack):
            raise TypeError(f"gnss must be a GnssTrack or None (got {type(self.gnss).__name__})")
        object.__setattr__(self, "device", dict(self.device))
        object.__setattr__(self, "pauses", tuple((float(a), float(b)) for a, b in self.pauses))

    # ------------------------------------------------------------------ properties
    @property
    def duration_s(self) -> float:
        """Length of the span that both IMU streams cover, s."""
        t0, t1 = self.imu_span_s
        return max(0.0, t1 - t0)

    @property
    def imu_span_s(self) -> tuple[float, float]:
        """(first, last) time covered by both accelerometer and gyroscope, s."""
        return (max(self.accel_time_s[0], self.gyro_time_s[0]),
                min(self.accel_time_s[-1], self.gyro_time_s[-1]))

    @property
    def accel_rate_hz(self) -> float:
        """Median accelerometer sampling rate, Hz."""
        return float(1.0 / np.median(np.diff(self.accel_time_s)))

    @property
    def gyro_rate_hz(self) -> float:
        """Median gyroscope sampling rate, Hz."""
        return float(1.0 / np.median(np.diff(self.gyro_time_s)))

    def gaps(self, max_gap_s: float = 0.5) -> list[tuple[float, float]]:
        """Intervals longer than ``max_gap_s`` with no sample from one of the IMU streams, s."""
        out = []
        for t in (self.accel_time_s, self.gyro_time_s):
            d = np.diff(t)
            for i in np.flatnonzero(d > max_gap_s):
                out.append((float(t[i]), float(t[i + 1])))
        return sorted(out)

    # ------------------------------------------------------------------ methods
    def aligned(self, rate_hz: float, *, t0_s: float | None = None,
                t1_s: float | None = None, antialias: bool = True) -> AlignedImu:
        """Both IMU streams on one uniform clock at ``rate_hz``.

        The clock starts at the first time both streams cover (or ``t0_s``) and ends at the
        last. A stream sampled faster than ``rate_hz`` (by more than ``ANTIALIAS_ABOVE``) is
        first low-passed at ``ANTIALIAS_FRAC`` of the new rate (zero-phase Butterworth of
        order 4, on a uniform clock at its own rate), so that what lies above the new Nyquist
        frequency does not fold back into the band; then every stream is interpolated
        linearly. At its own rate a stream is only interpolated.

        Parameters
        ----------
        rate_hz : float
            Rate of the common clock, Hz.
        t0_s, t1_s : float, optional
            Span to cover, s; clipped to what both streams cover.
        antialias : bool
            Low-pass a stream before its rate drops (default). False: interpolation only.
        """
        if not np.isfinite(rate_hz) or rate_hz <= 0:
            raise ValueError(f"rate_hz must be a positive number (got {rate_hz!r})")
        a, b = self.imu_span_s
        if t0_s is not None:
            a = max(a, float(t0_s))
        if t1_s is not None:
            b = min(b, float(t1_s))
        if b <= a:
            raise ValueError(
                "the accelerometer and gyroscope clocks do not overlap"
                + (f" in {self.source}" if self.source else "")
            )
        n = int(np.floor((b - a) * rate_hz + 1e-9)) + 1
        if n > MAX_ALIGNED_SAMPLES:
            raise ValueError(
                f"aligning {b - a:.3g} s at {rate_hz:g} Hz would make {n} samples (at most "
                f"{MAX_ALIGNED_SAMPLES}); the clock spans more than any drive"
                + (f" in {self.source}" if self.source else ""))
        t = a + np.arange(n) / rate_hz
        where = f" in {self.source}" if self.source else ""
        acc = _resampled(self.accel_time_s, self.accel_b, t, float(rate_hz), antialias, where)
        gyr = _resampled(self.gyro_time_s, self.gyro_b, t, float(rate_hz), antialias, where)
        return AlignedImu(t, acc, gyr, float(rate_hz))

    def slice(self, t0_s: float, t1_s: float) -> "Recording":
        """The part of the recording between ``t0_s`` and ``t1_s`` (inclusive), s."""
        ma = (self.accel_time_s >= t0_s) & (self.accel_time_s <= t1_s)
        mg = (self.gyro_time_s >= t0_s) & (self.gyro_time_s <= t1_s)
        gnss = self.gnss
        if gnss is not None:
            m = (gnss.time_s >= t0_s) & (gnss.time_s <= t1_s)
            gnss = GnssTrack(*(getattr(gnss, f)[m] for f in (
                "time_s", "lat_deg", "lon_deg", "height_m", "speed_mps", "heading_deg",
                "h_accuracy_m", "v_accuracy_m")), source=gnss.source)
        return Recording(self.accel_time_s[ma], self.accel_b[ma], self.gyro_time_s[mg],
                         self.gyro_b[mg], gnss, self.device, self.start_unix_s,
                         tuple(p for p in self.pauses if p[1] >= t0_s and p[0] <= t1_s),
                         self.source)

    def __repr__(self) -> str:
        g = f", {len(self.gnss)} GNSS fixes" if self.gnss is not None else ""
        return (f"Recording({self.duration_s:.1f} s, accel {self.accel_rate_hz:.1f} Hz, "
                f"gyro {self.gyro_rate_hz:.1f} Hz{g}, source={self.source!r})")


def degrade(rec: Recording, rate_hz: float | None = None, lowpass_hz: float | None = None) -> Recording:
    """The recording as a lesser phone or logger would give it: low-passed at ``lowpass_hz``
    (zero-phase Butterworth, order 4) and/or resampled to ``rate_hz`` (by
    :meth:`Recording.aligned`, which low-passes before the rate drops); its GNSS as it was.
    Both None: the recording itself. A rate above the recording's own, or a low-pass at 0.45
    of its rate or above, is an error (neither would make it any less)."""
    from scipy import signal

    if rate_hz is None and lowpass_hz is None:
        return rec
    fs = rec.accel_rate_hz
    where = f"{rec.source}: " if rec.source else ""
    if rate_hz is not None and not (np.isfinite(rate_hz) and 0 < rate_hz <= 1.001 * fs):
        raise ValueError(f"{where}cannot resample to {rate_hz!r} Hz: the recording is sampled at {fs:.1f} Hz "
                         f"(a degraded copy has a lower rate, above 0)")
    if lowpass_hz is not None and not (np.isfinite(lowpass_hz) and 0 < lowpass_hz < 0.45 * fs):
        raise ValueError(f"{where}cannot low-pass at {lowpass_hz!r} Hz: the recording is sampled at {fs:.1f} Hz "
                         f"(a low-pass lies above 0 and below {0.45 * fs:.1f} Hz)")
    imu = rec.aligned(fs)
    a, w, t = imu.accel_b, imu.gyro_b, imu.time_s
    if lowpass_hz is not None:
        sos = signal.butter(4, lowpass_hz, fs=fs, output="sos")
        a, w = signal.sosfiltfilt(sos, a, axis=0), signal.sosfiltfilt(sos, w, axis=0)
    out = Recording(t, a, t, w, rec.gnss, rec.device, rec.start_unix_s, rec.pauses, rec.source)
    if rate_hz:
        low = out.aligned(rate_hz)
        out = Recording(low.time_s, low.accel_b, low.time_s, low.gyro_b, rec.gnss, rec.device,
                        rec.start_unix_s, rec.pauses, rec.source)
    return out
