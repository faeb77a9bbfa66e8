"""Realism: the same figures on simulated and on real phyphox car recordings.

The figures are those of the real data's README (shared/data/phyphox-car-gyor): gravity
direction from the mean accelerometer vector; vertical = projection on it minus |g|;
Welch PSD with 1024-sample segments; RMS in bands; the PSD peak; gyroscope RMS per phone
axis; the median GNSS speed. To compare like with like, every recording is first put on
a uniform clock at the real recordings' rate (about 100 Hz) with an anti-alias filter, as
the real iPhone did.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import signal

__all__ = ["RealismFigures", "realism_figures", "slow_forward_error", "BANDS_HZ"]

BANDS_HZ = ((0.5, 3.0), (3.0, 10.0), (10.0, 30.0))


class RealismFigures(NamedTuple):
    vertical_rms: float
    band_rms: tuple          # one per BANDS_HZ
    psd_peak_hz: float
    gyro_rms: tuple          # x, y, z in the phone frame, rad/s
    rate_rms_vehicle: tuple  # roll, pitch, yaw rate in the vehicle frame, rad/s
    median_speed_mps: float
    psd_freq_hz: np.ndarray
    psd: np.ndarray          # (m/s²)²/Hz
    #: how far the forward specific force strays from the GNSS speed's derivative over
    #: half a minute, m/s² (:func:`slow_forward_error`: the road's grade, the levelling's and
    #: the mounting's errors; what dead reckoning integrates); NaN without GNSS speed
    slow_forward_mps2: float = float("nan")


def realism_figures(recording, *, rate_hz: float = 99.6) -> RealismFigures:
    fs_in = recording.accel_rate_hz
    imu = recording.aligned(fs_in)
    acc, gyr = imu.accel_b, imu.gyro_b
    if fs_in > 1.05 * rate_hz:
        sos = signal.butter(8, 0.45 * rate_hz, fs=fs_in, output="sos")
        acc = signal.sosfiltfilt(sos, acc, axis=0)
        gyr = signal.sosfiltfilt(sos, gyr, axis=0)
    if fs_in > 1.05 * rate_hz:
        t = np.arange(imu.time_s[0], imu.time_s[-1], 1.0 / rate_hz)
        acc = np.column_stack([np.interp(t, imu.time_s, acc[:, k]) for k in range(3)])
        gyr = np.column_stack([np.interp(t, imu.time_s, gyr[:, k]) for k in range(3)])
    else:  # already at the real rate: use the samples as they are
        acc, gyr = recording.accel_b, np.column_stack(
            [np.interp(recording.accel_time_s, recording.gyro_time_s, recording.gyro_b[:, k])
             for k in range(3)])
        t = recording.accel_time_s
        rate_hz = fs_in
    g = acc.mean(axis=0)
    vert = acc @ (g / np.linalg.norm(g)) - np.linalg.norm(g)
    f, p = signal.welch(vert, fs=rate_hz, nperseg=1024)
    bands = tuple(float(np.sqrt(np.trapezoid(p[(f >= a) & (f < b)], f[(f >= a) & (f < b)])))
                  for a, b in BANDS_HZ)
    m = f >= 0.5
    peak = float(f[m][np.argmax(p[m])])
    speed = np.nan
    if recording.gnss is not None:
        sp = recording.gnss.speed_mps
        speed = float(np.nanmedian(sp)) if np.any(np.isfinite(sp)) else np.nan
    # roll, pitch and yaw rates: resolve the gyro in the vehicle frame with the mounting
    # estimated from the data (the same estimator for real and simulated drives)
    from strapdown import estimate_mounting_yaw

    t_u = np.arange(acc.shape[0]) / rate_hz
    try:
        mount = estimate_mounting_yaw(t_u, acc, gyr)
        w_v = gyr @ mount.mat_vb.T
    except ValueError:
        mount, w_v = None, np.full_like(gyr, np.nan)
    rpy = tuple(float(x) for x in np.sqrt(np.mean(w_v ** 2, axis=0)))
    slow = float("nan")
    if recording.gnss is not None and mount is not None:
        slow = slow_forward_error(t, acc @ mount.mat_vb[0], recording.gnss)
    return RealismFigures(float(np.sqrt(np.mean(vert ** 2))), bands, peak,
                          tuple(float(x) for x in np.sqrt(np.mean(gyr ** 2, axis=0))), rpy, speed, f, p, slow)


def slow_forward_error(time_s, a_fwd, gnss, *, block_s: float = 30.0, cutoff_hz: float = 0.1,
                       moving_mps: float = 3.0) -> float:
    """The sd over ``block_s`` blocks of the forward specific force ``a_fwd`` (m/s², at
    ``time_s``) less the GNSS speed's derivative, both low-passed at ``cutoff_hz``, over the
    blocks spent moving above ``moving_mps``, its mean removed, m/s²; NaN with fewer than
    three such blocks. On a level road with a perfect levelling this is the GNSS speed's own
    error; a grade of ``p`` adds about ``9.8 p`` where it changes from block to block."""
    ok = np.isfinite(gnss.speed_mps) & gnss.valid()
    if ok.sum() < 10:
        return float("nan")
    t = np.arange(max(time_s[0], gnss.time_s[ok][0]), min(time_s[-1], gnss.time_s[ok][-1]), 1.0)
    if t.size < 3 * block_s:
        return float("nan")
    fs = 1.0 / float(np.median(np.diff(time_s)))
    lp = signal.butter(2, min(0.5, 0.4 * fs), fs=fs, output="sos")
    af = np.interp(t, time_s, signal.sosfiltfilt(lp, a_fwd))
    v = np.interp(t, gnss.time_s[ok], gnss.speed_mps[ok])
    r = signal.sosfiltfilt(signal.butter(2, cutoff_hz, fs=1.0, output="sos"), af - np.gradient(v, t))
    n = int(block_s)
    means = [np.mean(r[i:i + n]) for i in range(0, r.size - n + 1, n) if np.all(v[i:i + n] > moving_mps)]
    return float(np.std(means)) if len(means) >= 3 else float("nan")
