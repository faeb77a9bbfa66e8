"""``python -m fusion.benchmark delay``: error against the delay of fixed-lag smoothing.

Each test drive is replayed through :class:`fusion.OnlineLocator` with ``lag_windows`` K =
0 (the causal filter), 1, 2, 5 and 10: each fix then comes K windows (K strides, 2 s each by
default) late and uses the evidence of those windows. The full forward-backward smoother is
the limit. The model is trained and tuned as in the pipeline (labels from GNSS).
"""
from __future__ import annotations

import numpy as np

__all__ = ["run", "format_table"]


def run(scenario: str = "car-quick", *, lags=(0, 1, 2, 5, 10), cache=".cache/sim", seed: int = 0,
        progress: bool = True) -> dict:
    from ..metrics import distance_errors
    from ..online import OnlineLocator
    from ..pipeline import train_from_gnss, truth_on_route

    camp, pos = train_from_gnss(scenario, cache, seed, progress=progress)
    route = pos.route
    errs = {k: [] for k in lags}
    errs["smoothed"] = []
    for d in camp.split("test"):
        rec = camp.recording(d)
        truth = truth_on_route(camp.truth(d), route)
        rate = rec.accel_rate_hz
        imu = rec.aligned(rate)
        for k in lags:
            loc = OnlineLocator(pos, rate, t0_s=float(imu.time_s[0]), lag_windows=int(k))
            fixes = []
            step = int(rate)
            for i in range(0, imu.time_s.size, step):
                fixes += loc.push(imu.accel_b[i:i + step], imu.gyro_b[i:i + step])
            fixes += loc.flush()
            t = np.array([f.time_s for f in fixes])
            errs[k].append(distance_errors(route, np.array([f.s_m for f in fixes]), np.interp(t, truth.time_s, truth.s_m)))
        tk = pos.locate(rec, smooth=True)
        errs["smoothed"].append(distance_errors(route, tk.s_smooth_m, np.interp(tk.time_s, truth.time_s, truth.s_m)))
        if progress:
            print(f"  {d.drive_id}: " + ", ".join(f"K={k}: {np.mean(errs[k][-1]):.0f} m" for k in lags), flush=True)
    stride = pos.config.preprocess.stride_s
    rows = []
    for k in list(lags) + ["smoothed"]:
        e = np.concatenate(errs[k])
        rows.append({"lag_windows": k, "delay_s": (k * stride if k != "smoothed" else None),
                     "mean_m": float(e.mean()), "median_m": float(np.median(e)), "p95_m": float(np.percentile(e, 95))})
    return {"scenario": scenario, "n_test": len(camp.split("test")), "rows": rows, "tuning": getattr(pos, "tuning_", None)}


def format_table(res: dict) -> str:
    lines = [f"fixed-lag smoothing on {res['scenario']} ({res['n_test']} test drives, labels from GNSS)", "",
             "| lag K (windows) | delay s | mean m | median m | p95 m |", "|---|---|---|---|---|"]
    for r in res["rows"]:
        d = "whole drive" if r["delay_s"] is None else f"{r['delay_s']:g}"
        lines.append(f"| {r['lag_windows']} | {d} | {r['mean_m']:.1f} | {r['median_m']:.1f} | {r['p95_m']:.1f} |")
    return "\n".join(lines)
