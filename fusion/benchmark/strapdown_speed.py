"""Speed of P and of the mechanization on a 1-hour, 200 Hz recording (a synthetic one).

The IMU samples are a stationary phone plus white noise: speed does not depend on the
values. pyins's integrator (the ``ref`` extra) runs on the same samples when installed, like
for like: both start from arrays already in memory, so pyins's increments (its input form)
and its data frame are made before its clock starts, as our arrays are.
"""
from __future__ import annotations

import time

import numpy as np

import strapdown as sd


def run(duration_s: float = 3600.0, rate_hz: float = 200.0, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    n = int(duration_s * rate_hz)
    t = np.arange(n) / rate_hz
    accel = rng.normal(0, 0.3, (n, 3)) + [0.0, 0.0, 9.81]
    gyro = rng.normal(0, 0.01, (n, 3))
    out = {"samples": n, "duration_s": duration_s, "rate_hz": rate_hz}

    sd.preprocess_uniform(t[:4000], accel[:4000], gyro[:4000])  # warm caches
    t0 = time.perf_counter()
    sd.preprocess_uniform(t, accel, gyro)
    dt = time.perf_counter() - t0
    out["P_samples_per_s"] = n / dt
    out["P_s"] = dt

    kw = dict(lat0_rad=47.68 * sd.DEG, lon0_rad=17.65 * sd.DEG, h0_m=0.0, rpy0=(0.0, 0.0, 0.0))
    sd.mechanize(t[:10], gyro[:10], accel[:10], **kw)  # compile
    t0 = time.perf_counter()
    sd.mechanize(t, gyro, accel, **kw)
    dt = time.perf_counter() - t0
    out["mechanize_samples_per_s"] = n / dt
    out["mechanize_s"] = dt
    out["mechanize_x_realtime"] = duration_s / dt
    try:
        import pandas as pd
        from pyins import strapdown as pstrap
    except ImportError:
        out["pyins"] = "not installed (pip install .[ref])"
        return out
    imu = pd.DataFrame(np.hstack([gyro, accel]), index=pd.Index(t, name="time"),
                       columns=["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"])
    pva = pd.Series({"lat": 47.68, "lon": 17.65, "alt": 0.0, "VN": 0.0, "VE": 0.0, "VD": 0.0,
                     "roll": 0.0, "pitch": 0.0, "heading": 0.0})
    small = imu.iloc[:100]
    pstrap.Integrator(pva).integrate(pstrap.compute_increments_from_imu(small, "rate"))
    increments = pstrap.compute_increments_from_imu(imu, "rate")   # pyins's input, before the clock
    t0 = time.perf_counter()
    pstrap.Integrator(pva).integrate(increments)
    dt = time.perf_counter() - t0
    out["pyins_samples_per_s"] = n / dt
    out["pyins_s"] = dt
    out["ours_over_pyins"] = out["mechanize_samples_per_s"] / out["pyins_samples_per_s"]
    return out


def format_table(res: dict) -> str:
    lines = [f"strapdown speed: {res['samples']} samples ({res['duration_s'] / 3600:.1f} h at "
             f"{res['rate_hz']:.0f} Hz)",
             f"  P (low-pass, 20 Hz, level, windows): {res['P_samples_per_s']:.3g} samples/s "
             f"({res['P_s']:.2f} s)",
             f"  mechanization: {res['mechanize_samples_per_s']:.3g} samples/s ({res['mechanize_s']:.2f} s, "
             f"{res['mechanize_x_realtime']:.0f}x real time at 200 Hz)"]
    if "pyins_samples_per_s" in res:
        lines.append(f"  pyins Integrator: {res['pyins_samples_per_s']:.3g} samples/s "
                     f"({res['pyins_s']:.2f} s); ours / pyins = {res['ours_over_pyins']:.1f}")
    else:
        lines.append(f"  pyins: {res['pyins']}")
    return "\n".join(lines)
