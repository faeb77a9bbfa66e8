"""The notebooks run top to bottom, and the main job runs end to end on a small scenario."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "examples").glob("*.ipynb")))
def test_notebook_runs(name, tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    nb = nbformat.read(ROOT / "examples" / name, as_version=4)
    assert not any(c.get("outputs") for c in nb.cells if c.cell_type == "code"), "commit notebooks without outputs"
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}})
    client.execute()


def _pipeline(out_dir, cache, *extra):
    out = subprocess.run([sys.executable, "-m", "fusion.pipeline", "--scenario", "car-quick", "--out",
                          str(out_dir), "--cache", str(cache), "--jobs", "2", *extra],
                         capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    return out


@pytest.fixture(scope="module")
def main_run(tmp_path_factory):
    """The main job on car-quick, run once for the tests below."""
    run = tmp_path_factory.mktemp("main") / "run"
    return run, _pipeline(run, ROOT / ".cache" / "sim")


def test_main_job_end_to_end(main_run):
    run, out = main_run
    assert "joint filter (ours)" in out.stdout
    for f in ("report.md", "report.json", "error_cdf.png", "model/positioner.json"):
        assert (run / f).is_file()
    # the headline figures of the seeded car-quick run, pinned so that a regression shows.
    # Measured 2026-12-14 (python -m fusion.pipeline --scenario car-quick, SIM_VERSION 6,
    # labels from GNSS, with the calibrated stillness detector, the learned dead-reckoning
    # scale and the road-profile match, its gain tuned; P's gravity from quasi-static
    # blocks; the turn speed from a 0.5 Hz low-pass; since format 5 the road profile as a
    # likelihood ratio and the off-route layer): joint filter 9.2 m, smoothed 8.3 m,
    # segment HMM 54.9 m, L 139.9 m, along-route DR 52.8 m, constant speed 104.0 m.
    s = json.loads((run / "report.json").read_text())["summary"]
    assert s["fused"]["mean_m"] == pytest.approx(9.2, abs=4.0)
    assert s["smoothed"]["mean_m"] == pytest.approx(8.3, abs=4.0)
    assert s["smoothed"]["mean_m"] <= s["fused"]["mean_m"] + 2.0
    assert s["fused"]["mean_m"] < s["hmm"]["mean_m"] < s["paper"]["mean_m"] + 5.0
    assert s["fused"]["mean_m"] < s["along_dr"]["mean_m"] and s["fused"]["mean_m"] < s["const_speed"]["mean_m"]
    assert s["online"]["mean_m"] == pytest.approx(s["fused"]["mean_m"], rel=1e-9)
    assert 0.8 <= s["fused"]["within_2sd"] <= 1.0


def test_main_job_on_a_dask_cluster_gives_the_local_figures(main_run, tmp_path):
    # the campaign simulated from scratch on a LocalCluster of two workers and the test
    # drives located there: every figure of the report is the local run's
    pytest.importorskip("distributed")
    run, _ = main_run
    out = _pipeline(tmp_path / "run", tmp_path / "cache", "--scheduler", "local:2")
    assert "joint filter (ours)" in out.stdout
    local = json.loads((run / "report.json").read_text())["summary"]
    dask = json.loads((tmp_path / "run" / "report.json").read_text())["summary"]
    assert dask.keys() == local.keys()
    for k in local:
        for f in ("mean_m", "median_m", "p95_m", "max_m"):
            assert dask[k][f] == pytest.approx(local[k][f], rel=1e-9, abs=1e-9), (k, f)


def test_detours_are_reported_and_recovered(main_run):
    # the main job's saved car-quick model (labels from GNSS) on drives that leave the route
    # round a block and rejoin it (fusion.benchmark.recovery, as the benchmark runs them)
    from fusion.benchmark.recovery import run

    run_dir, _ = main_run
    res = run("car-quick", model=run_dir / "model", cache=ROOT / ".cache" / "sim", n_detours=4, progress=False)
    # after rejoining, the error is back within 30 m (or twice its level before the
    # detour) for five windows within 35 windows (70 s; the block drives 413 m for 190 m of
    # route, so the belief comes back 220 m ahead), in three of the four detours at least,
    # and within the drive in all. Measured 2026-12-14: 13, 30, 19 and 12 windows
    back = [d["recovery_windows"] for d in res["detours"]]
    assert None not in back and sum(b <= 35 for b in back) >= 3, back
    # the on-route chance is high on the route, and lower off it on average; it tells them
    # apart only weakly (measured: ROC area 0.71, mean 0.94 on and 0.90 off the route)
    o = res["on_route_prob"]["filtered"]
    assert o["mean_on"] >= 0.8 and o["on_called_off"] <= 0.15 and o["mean_off"] < o["mean_on"]
    assert 0.6 <= o["auc"] <= 1.0
    # a 60 s gap and 20 confidently wrong windows: back within 30 windows (measured 25 and 7)
    assert res["gap_recovery_windows"] and all(g is not None and g <= 30 for g in res["gap_recovery_windows"])
    assert all(w["recovery_windows"] is not None and w["recovery_windows"] <= 30 for w in res["wrong_windows"])
