"""The notebooks run top to bottom, and the main job runs end to end on a small scenario."""
import os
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


def test_main_job_end_to_end(tmp_path):
    out = subprocess.run([sys.executable, "-m", "fusion.pipeline", "--scenario", "car-quick", "--out",
                          str(tmp_path / "run"), "--cache", str(ROOT / ".cache" / "sim"), "--jobs", "2"],
                         capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "HMM + Kalman filter (ours)" in out.stdout
    for f in ("report.md", "report.json", "error_cdf.png", "model/positioner.json"):
        assert (tmp_path / "run" / f).is_file()
