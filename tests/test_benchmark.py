"""The benchmark's own harness: what it reports, not how fast anything is."""
import numpy as np

from fusion.benchmark import filter_speed as fs


def test_filter_speed_reports_the_median_and_range_of_repeated_timings(monkeypatch):
    monkeypatch.setattr(fs, "REPEATS", 3)
    r = fs._time_filter(400.0, 4, 10.0, 5, np.random.default_rng(0))
    assert r["repeats"] == 3 and r["cells"] == 40
    lo, hi = r["ms_range"]
    assert 0 < lo <= r["ms_per_window"] <= hi
    assert fs._spread([3.0, 1.0, 2.0, 10.0]) == {"median": 2.5, "min": 1.0, "max": 10.0, "repeats": 4}
    new = {"one_core": True, "joint_car_10m": {**r, "states": 40 * 46},
           "joint_1e4_cells": {"cells": 10000, "states": 460000, "ms_per_window": 6.0, "ms_range": [5.0, 9.0]},
           "profile_car": {"whole_route_ms_per_window": 2.0, "whole_route_ms_range": [1.5, 2.5],
                           "band_600m_ms_per_window": 0.8, "band_600m_ms_range": [0.6, 0.9]},
           "locate": {"drive_s": 600.0, "rate_hz": 200.0, "windows": 300, "wall_s": 1.0,
                      "x_real_time": 600.0, "x_real_time_range": [500.0, 700.0]}}
    table = fs.format_table(new)
    assert "median of 3" in table and "6.00 (5.00-9.00)" in table and "600x real time; 500-700x" in table
    assert "5 m cells" not in table
    new["joint_car_5m"] = {"cells": 1200, "states": 55200, "ms_per_window": 0.7, "ms_range": [0.6, 0.9]}
    assert "| the same, 5 m cells | 1200 cells, 55200 states | 0.70 (0.60-0.90) |" in fs.format_table(new)
    # a JSON written before the repeats (one timing each) still renders, without ranges
    old = {"one_core": True, "joint_car_10m": {"cells": 600, "states": 27600, "ms_per_window": 0.5},
           "joint_1e4_cells": {"cells": 10000, "states": 460000, "ms_per_window": 6.0},
           "profile_car": {"whole_route_ms_per_window": 2.0, "band_600m_ms_per_window": 0.8}}
    table = fs.format_table(old)
    assert "| 0.50 |" in table and "median" not in table


def test_gravity_drift_measures_the_levelling_error():
    # a phone that stands still for a minute: P's gravity is the stops' gravity (no drift);
    # told that the phone stood only where its samples were tilted by 10 deg, the drift is 10 deg
    from types import SimpleNamespace

    from scipy.spatial.transform import Rotation

    from fusion import Recording
    from fusion.benchmark.gravity_drift import drive_drift, format_table

    rng = np.random.default_rng(0)
    t = np.arange(0.0, 60.0, 0.01)
    tilt = Rotation.from_euler("ZYX", [0.3, 0.4, -0.2])
    acc = tilt.apply(np.column_stack([0 * t, 0 * t, np.full(t.size, 9.81)]), inverse=True) + rng.normal(0, 0.02, (t.size, 3))
    gyr = rng.normal(0.0, 0.002, (t.size, 3))
    rec = Recording(t, acc, t, gyr, source="still")
    still = SimpleNamespace(time_s=t, speed_mps=np.zeros(t.size))
    r = drive_drift(rec, still)
    assert r["mean_deg"] < 0.2 and r["max_deg"] < 0.5 and r["remounts_s"] == []
    other = acc.copy()
    other[: t.size // 10] = Rotation.from_euler("y", 10.0, degrees=True).apply(acc[: t.size // 10])
    moving_after = SimpleNamespace(time_s=t, speed_mps=np.where(t < 6.0, 0.0, 5.0))
    r2 = drive_drift(Recording(t, other, t, gyr, source="tilted"), moving_after)
    # (P follows the untilted samples once five blocks agree on them: the drift reaches the
    # 10 deg between the two gravities, and no more)
    assert 9.5 < r2["max_deg"] < 10.5 and 3.0 < r2["mean_deg"] < r2["max_deg"]
    assert drive_drift(rec, SimpleNamespace(time_s=t, speed_mps=np.full(t.size, 5.0))) is None
    table = format_table({"scenario": "x", "seed": 0, "rates": {"native": {"d": {**r, "simulated_remount_s": None}}}})
    assert "| native | 1 |" in table and "0 on 0 drives" in table


def test_one_drive_table_reports_each_training_drive_and_their_mean():
    from fusion.benchmark.one_drive import ESTIMATORS, format_table

    def row(name, ours):
        return {"train_drive": name, "route_length_m": 5912.4,
                "mean_m": {k: ours * (i + 1) for i, (k, _) in enumerate(ESTIMATORS)},
                "max_m": {k: 10 * ours for k, _ in ESTIMATORS}, "within_2sd": 0.9667, "r_off": [0.15, 0.16]}

    res = {"scenario": "car-one", "n_segments": 20, "n_test": 4, "test_drives": [], "rows": [row("a", 10.0), row("b", 20.0)]}
    table = format_table(res)
    # columns: L, HMM, ours, smoothed (1x, 2x, 3x, 4x the row's figure here), ours' max and coverage
    assert "| a | 5912 | 10.0 | 20.0 | 30.0 | 40.0 | 100 | 96.7 % |" in table
    assert "| mean | - | 15.0 | 30.0 | 45.0 | 60.0 | - | - |" in table
    assert "20 segments, 4 test drives" in table
