"""Speed of the fusion on one core: the joint filter's step, the road-profile update, and
``locate`` end to end against real time.

The process pins itself to one CPU first (``os.sched_setaffinity``, where the system has it),
so that the figures are one core's whatever the machine. Each figure is timed ``REPEATS``
times in a row and reported as the median with its range: a shared machine's speed drifts
(on the 2-core AMD EPYC of docs/RESULTS.md, by 25-50 % within an hour), and one timing of
one loop says little.
"""
from __future__ import annotations

import os
import time

import numpy as np


#: how many times each figure is timed
REPEATS = 5


def _spread(values) -> dict:
    """Median, least and most of repeated timings."""
    v = np.asarray(values, float)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()), "repeats": int(v.size)}


def _one_core() -> bool:
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        return True
    except (AttributeError, OSError):
        return False


def _time_filter(length_m: float, n_segments: int, cell_m: float, n_windows: int, rng) -> dict:
    from ..estimators.joint import JointFilter, JointFilterConfig, JointGrid

    cfg = JointFilterConfig(cell_m=cell_m)
    grid = JointGrid.make(length_m, n_segments, cfg)
    jf = JointFilter(grid, cfg, speed_profile_mps=np.full(grid.centres_m.size, 12.0))
    liks = rng.uniform(0.2, 1.0, (n_windows, n_segments))
    jf.predict(2.0, 1.0, 0.3)             # compile and cache outside the clock
    jf.update(liks[0], 12.0, 1.0)
    # each window as the fuser runs it: the dead reckoning's change of speed as a control
    # (a motion model built per window), the profile's pull at one of its weights
    dvs = rng.normal(0.0, 0.5, n_windows)
    runs = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for k in range(n_windows):
            jf.predict(2.0, 0.25, dvs[k])
            jf.update(liks[k], 12.0 + rng.normal(), 1.0)
            jf.estimate()
        runs.append(1e3 * (time.perf_counter() - t0) / n_windows)
    sp = _spread(runs)
    return {"cells": int(grid.centres_m.size), "states": int(grid.centres_m.size * grid.speeds_mps.size),
            "ms_per_window": sp["median"], "ms_range": [sp["min"], sp["max"]], "repeats": sp["repeats"]}


def _time_profile(length_m: float, rng, n_windows: int = 300) -> dict:
    from ..vibration_map import ProfileMatcher, VibrationMap

    n = int(np.ceil(length_m / 2.0))
    vmap = VibrationMap(2.0, rng.normal(size=n), np.ones(n, int), [])
    edges = np.arange(0.0, length_m + 10.0, 10.0)
    out = {}
    for label, half_m in (("whole_route", None), ("band_600m", 300.0)):
        m = ProfileMatcher(vmap, 200.0)
        for _ in range(20):
            m.push(rng.normal(size=8), 12.0, 2.0)
        centre = 0.5 * length_m
        prior = np.ones(edges.size - 1) if half_m is None else \
            ((edges[:-1] > centre - half_m) & (edges[:-1] < centre + half_m)).astype(float)
        runs = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            for _ in range(n_windows):
                m.push(rng.normal(size=8), 12.0, 2.0)
                m.likelihood(edges, prior, 3.0, 24.0)
            runs.append(1e3 * (time.perf_counter() - t0) / n_windows)
        sp = _spread(runs)
        out[f"{label}_ms_per_window"] = sp["median"]
        out[f"{label}_ms_range"] = [sp["min"], sp["max"]]
    return out


def _time_locate(model_dir, recording) -> dict:
    from ..positioner import RoutePositioner

    pos = RoutePositioner.load(model_dir)
    if hasattr(pos.segmentor, "n_jobs"):
        pos.segmentor.n_jobs = 1
    pos.locate(recording.slice(recording.imu_span_s[0], recording.imu_span_s[0] + 60.0))   # warm the caches
    walls = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        tk = pos.locate(recording)
        walls.append(time.perf_counter() - t0)
    sp = _spread(walls)
    d = float(recording.duration_s)
    return {"drive_s": d, "rate_hz": float(recording.accel_rate_hz), "windows": len(tk), "wall_s": sp["median"],
            "wall_range_s": [sp["min"], sp["max"]], "x_real_time": d / sp["median"],
            "x_real_time_range": [d / sp["max"], d / sp["min"]], "repeats": sp["repeats"]}


def run(*, model_dir=None, recording=None, seed: int = 0) -> dict:
    """Figures of the module docstring; ``locate`` only with a saved model and a recording."""
    rng = np.random.default_rng(seed)
    out = {"one_core": _one_core()}
    out["joint_car_10m"] = _time_filter(5919.0, 40, 10.0, 500, rng)
    # the car's validation drives choose 5 m cells (fusion.tuning.CELL_SIZES)
    out["joint_car_5m"] = _time_filter(5919.0, 40, 5.0, 500, rng)
    out["joint_1e4_cells"] = _time_filter(100_000.0, 1250, 10.0, 100, rng)
    out["profile_car"] = _time_profile(5919.0, rng)
    if model_dir is not None and recording is not None:
        out["locate"] = _time_locate(model_dir, recording)
    return out


def format_table(res: dict) -> str:
    """The markdown table: medians, with the range of the repeated timings where the JSON has
    them (older JSON: one timing)."""
    from ..vibration_map import BAND_MARGIN_M

    def ms(x, rng=None):
        return f"{x:.2f}" if not rng else f"{x:.2f} ({rng[0]:.2f}-{rng[1]:.2f})"

    j, k, p = res["joint_car_10m"], res["joint_1e4_cells"], res["profile_car"]
    reps = j.get("repeats")
    head = "ms per 2 s window" + (f" (median of {reps}, range)" if reps else "")
    lines = [f"| what | size | {head} |", "|---|---|---|",
             f"| joint filter step (predict, update, read-out) | {j['cells']} cells, {j['states']} states | "
             f"{ms(j['ms_per_window'], j.get('ms_range'))} |"]
    if "joint_car_5m" in res:
        j5 = res["joint_car_5m"]
        lines.append(f"| the same, 5 m cells | {j5['cells']} cells, {j5['states']} states | "
                     f"{ms(j5['ms_per_window'], j5.get('ms_range'))} |")
    lines += [f"| the same, 10 m cells | {k['cells']} cells, {k['states']} states | {ms(k['ms_per_window'], k.get('ms_range'))} |",
             f"| road-profile update, prior over the whole route | 2960 map cells, 200 m stretch | "
             f"{ms(p['whole_route_ms_per_window'], p.get('whole_route_ms_range'))} |",
             f"| road-profile update, prior over 600 m (matched with {BAND_MARGIN_M:.0f} m beyond each side) | "
             f"the same | {ms(p['band_600m_ms_per_window'], p.get('band_600m_ms_range'))} |"]
    if "locate" in res:
        lo = res["locate"]
        xr = lo.get("x_real_time_range")
        per = 1e3 * lo["wall_s"] / lo["windows"]
        lines.append(f"| `locate`, end to end (forest, one core) | {lo['drive_s'] / 60:.1f} min at "
                     f"{lo['rate_hz']:.0f} Hz, {lo['windows']} windows | {per:.2f} "
                     f"({lo['x_real_time']:.0f}x real time" + (f"; {xr[0]:.0f}-{xr[1]:.0f}x" if xr else "") + ") |")
    lines.append("one core: " + ("yes (pinned)" if res.get("one_core") else "not pinned"))
    return "\n".join(lines)
