"""Dead reckoning on real phyphox car recordings, checked against their own GNSS.

No real recording of repeated drives exists here, so the segmentors cannot be tested on real
data; the inertial half of the library can. For each recording the route is its own GNSS
track (:meth:`fusion.Route.from_gnss`), the reference distance along it comes from the fixes
(:meth:`fusion.Route.distance_along`), and the reference speed is the phone's GNSS speed.
The dead reckoning sees the accelerometer and gyroscope only, starting at the first GNSS
position with the track's direction there.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

import strapdown as sd

from ..estimators.baselines import free_inertial_track, level_frame_dr_track
from ..io.phyphox import read_phyphox
from ..route import Route

__all__ = ["evaluate_recording", "run", "format_table"]


def evaluate_recording(path) -> dict:
    """Figures of the three dead reckonings on one recording with GNSS."""
    rec = read_phyphox(path)
    if rec.gnss is None:
        raise ValueError(f"{path}: no Location.csv, nothing to check the dead reckoning against")
    route = Route.from_gnss(rec, name=Path(path).name)
    g = rec.gnss
    t_imu0, t_imu1 = rec.imu_span_s
    ok = g.valid()
    t0, t1 = max(t_imu0, g.time_s[ok][0]), min(t_imu1, g.time_s[ok][-1])
    t = np.arange(t0, t1, 1.0)
    s_ref = route.distance_along(rec, t)
    rec = rec.slice(t0, t1)
    imu = rec.aligned(min(50.0, rec.accel_rate_hz))
    dr = sd.along_route_dead_reckoning(imu.time_s, imu.accel_b, imu.gyro_b)
    s_dr = s_ref[0] + np.interp(t, dr.time_s, dr.distance_m)
    v_dr = np.interp(t, dr.time_s, dr.speed_mps)
    gs = np.interp(t, g.time_s[np.isfinite(g.speed_mps)], g.speed_mps[np.isfinite(g.speed_mps)]) \
        if np.isfinite(g.speed_mps).sum() > 1 else np.full_like(t, np.nan)
    e_ref, n_ref = route.enu_at(s_ref)
    lv = level_frame_dr_track(rec, route, t, s0_m=float(s_ref[0]))
    fi = free_inertial_track(rec, route, t, s0_m=float(s_ref[0]))
    dist = float(s_ref[-1] - s_ref[0])
    err = s_dr - s_ref
    return {
        "recording": Path(path).name, "duration_s": float(t1 - t0), "distance_m": dist,
        "gnss_speed_median_mps": float(np.nanmedian(gs)),
        "dr_speed_median_mps": float(np.median(v_dr)),
        "speed_rms_error_mps": float(np.sqrt(np.nanmean((v_dr - gs) ** 2))),
        "along_mean_abs_error_m": float(np.mean(np.abs(err))),
        "along_final_error_m": float(err[-1]),
        "along_final_error_pct": float(100 * err[-1] / max(dist, 1.0)),
        "level_dr_mean_m": float(np.mean(np.hypot(lv.east_m - e_ref, lv.north_m - n_ref))),
        "free_ins_mean_m": float(np.mean(np.hypot(fi.east_m - e_ref, fi.north_m - n_ref))),
        "stationary_share": float(np.mean(dr.stationary)),
        "mounting_yaw_deg": float(np.degrees(dr.mounting.yaw_rad)),
    }


def run(root) -> list[dict]:
    """Every recording folder under ``root`` that has a GNSS track."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such folder of phyphox recordings")
    out = []
    for p in sorted(q for q in root.iterdir() if q.is_dir() or q.suffix == ".zip"):
        try:
            out.append(evaluate_recording(p))
        except ValueError as exc:  # a recording without GNSS: say so and go on
            out.append({"recording": p.name, "skipped": str(exc)})
    return out


def format_table(rows: list[dict]) -> str:
    head = ("| recording | s | GNSS m | GNSS / DR median speed m/s | speed RMS err m/s | along-route DR: "
            "mean abs m, final m (%) | level-frame DR mean m | free INS mean m |")
    lines = [head, "|" + "---|" * 8]
    for r in rows:
        if "skipped" in r:
            lines.append(f"| {r['recording']} | skipped: {r['skipped']} |")
            continue
        lines.append(
            f"| {r['recording']} | {r['duration_s']:.0f} | {r['distance_m']:.0f} | "
            f"{r['gnss_speed_median_mps']:.1f} / {r['dr_speed_median_mps']:.1f} | {r['speed_rms_error_mps']:.2f} | "
            f"{r['along_mean_abs_error_m']:.0f}, {r['along_final_error_m']:+.0f} ({r['along_final_error_pct']:+.1f} %) | "
            f"{r['level_dr_mean_m']:.0f} | {r['free_ins_mean_m']:.0f} |")
    return "\n".join(lines)
