"""``python -m fusion train`` and ``locate`` on phyphox exports, as a user runs them."""
import hashlib
import json
import shutil

import numpy as np
import pytest

from fusion.__main__ import main

from .conftest import require_gyor


def _digest(folder):
    h = hashlib.sha1()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_train_and_locate_on_exports(tiny_campaign, tmp_path, capsys, monkeypatch):
    c = tiny_campaign
    train = [str(c.root / d.export) for d in c.split("train")]
    test = [c.root / d.export for d in c.split("test")]
    before = _digest(c.root / "drives")
    model = tmp_path / "model"
    val = [str(c.root / d.export) for d in c.split("val")]
    assert main(["train", "--quiet", "--out", str(model), "--segments", "7", *train, "--validation", *val]) == 0
    assert "tuned on 3 held-out recordings" in capsys.readouterr().out
    assert json.loads((model / "positioner.json").read_text())["tuning"]["n_drives"] == 3
    assert (model / "positioner.json").is_file()
    # a broken export among the drives to locate: named, and the others still located
    broken = tmp_path / "broken"
    shutil.copytree(test[0], broken)
    acc = next(p for p in broken.iterdir() if p.name.lower().startswith("acc"))
    acc.write_text(acc.read_text(encoding="utf-8")[:5000].rsplit(",", 1)[0], encoding="utf-8")
    out = tmp_path / "located"
    rc = main(["locate", "--quiet", "--model", str(model), "--out", str(out), *map(str, test), str(broken)])
    err = capsys.readouterr().err
    assert rc == 1 and "broken" in err and "failed:" in err
    full = json.loads((out / "summary.json").read_text())
    summary = full["recordings"]
    assert len(summary) == len(test)
    assert [f["recording"] for f in full["failures"]] == [str(broken)]
    assert "broken" in full["failures"][0]["error"] and "Accelerometer.csv" in full["failures"][0]["error"]
    for p in test:
        name = p.name
        tr = np.genfromtxt(out / f"{name}.track.csv", delimiter=",", names=True)
        assert {"time_s", "s_m", "s_sd_m", "lat_deg", "lon_deg", "segment_hmm"} <= set(tr.dtype.names)
        assert np.all(np.isfinite(tr["s_m"])) and np.all(tr["s_sd_m"] > 0)
        assert (out / f"{name}.png").stat().st_size > 10_000
        # the simulated exports carry GNSS: the check against it is reported
        # not lost: below a uniform guess on the 700 m route (233 m in mean)
        assert summary[name]["mean_abs_error_vs_gnss_m"] < 200.0, summary
    # the simulated exports carry GNSS: the check against it is reported, and on average
    # the tiny model (3 training drives, 7 segments) does far better than a guess
    assert np.mean([summary[p.name]["mean_abs_error_vs_gnss_m"] for p in test]) < 100.0, summary
    # a GNSS that stops after 40 fixes: the check covers only the windows near its fixes (the
    # reference would otherwise hold its last value for the rest of the drive)
    short = tmp_path / "shortgnss"
    shutil.copytree(test[0], short)
    loc = short / "Location.csv"
    loc.write_text("\n".join(loc.read_text(encoding="utf-8").splitlines()[:41]) + "\n", encoding="utf-8")
    out_s = tmp_path / "located_short"
    assert main(["locate", "--quiet", "--model", str(model), "--out", str(out_s), str(short)]) == 0
    info = json.loads((out_s / "summary.json").read_text())["recordings"]["shortgnss"]
    tr = np.genfromtxt(out_s / "shortgnss.track.csv", delimiter=",", names=True)
    n_near = int(np.sum(tr["time_s"] <= 40.0 + 15.0 + 2.0))
    assert 0 < info["gnss_checked_windows"] <= n_near < info["windows"], info
    assert f"on the {info['gnss_checked_windows']} of {info['windows']} windows its fixes cover" in info["gnss_check"]
    # outputs are not overwritten, inputs never touched
    assert main(["locate", "--quiet", "--model", str(model), "--out", str(out), str(test[0])]) == 2
    assert "would overwrite" in capsys.readouterr().err
    assert main(["train", "--quiet", "--out", str(model), *train]) == 2
    # nor is anything written into a recording: an --out in an export's folder is refused first
    listed = sorted(p.name for p in short.iterdir())
    for where in (short, short / "located"):
        assert main(["locate", "--quiet", "--model", str(model), "--out", str(where), str(short)]) == 2
        assert "lies in the recording" in capsys.readouterr().err
    assert sorted(p.name for p in short.iterdir()) == listed
    assert main(["locate", "--quiet", "--anywhere", "--model", str(model), "--out", str(tmp_path / "any"),
                 str(test[0])]) == 0
    assert (tmp_path / "any" / f"{test[0].name}.track.csv").is_file()
    # in two worker processes: the same tracks, the same failure
    out2 = tmp_path / "located2"
    assert main(["locate", "--quiet", "--jobs", "2", "--model", str(model), "--out", str(out2),
                 *map(str, test), str(broken)]) == 1
    assert "broken" in capsys.readouterr().err
    for p in test:
        assert (out2 / f"{p.name}.track.csv").read_bytes() == (out / f"{p.name}.track.csv").read_bytes()
    assert [f["recording"] for f in json.loads((out2 / "summary.json").read_text())["failures"]] == [str(broken)]
    assert main(["locate", "--quiet", "--scheduler", "local:0", "--model", str(model), "--out",
                 str(tmp_path / "o3"), str(test[0])]) == 2
    assert "worker count" in capsys.readouterr().err
    # the engine itself fails after the first recording (a worker killed): that one is kept,
    # the others are named as not located, and the status says so
    import fusion.parallel

    def dies(fn, items, *, shared=None, consume=None, **kw):
        consume(0, fn(shared, items[0]))
        raise RuntimeError("worker killed")

    monkeypatch.setattr(fusion.parallel, "parallel_map", dies)
    out4 = tmp_path / "o4"
    assert main(["locate", "--quiet", "--model", str(model), "--out", str(out4), *map(str, test)]) == 1
    full4 = json.loads((out4 / "summary.json").read_text())
    assert list(full4["recordings"]) == [test[0].name]
    assert [f["recording"] for f in full4["failures"]] == [str(p) for p in test[1:]]
    assert all("not located: the parallel engine failed (RuntimeError: worker killed)" in f["error"]
               for f in full4["failures"])
    assert _digest(c.root / "drives") == before


def test_locate_refuses_a_recording_of_another_route(tmp_path, capsys):
    root = require_gyor()
    model = tmp_path / "m"
    assert main(["train", "--quiet", "--out", str(model), str(root / "rsq_q3-01")]) == 0
    rc = main(["locate", "--quiet", "--model", str(model), "--out", str(tmp_path / "o"),
               str(root / "rsq_q3-01"), str(root / "test-00")])
    assert rc == 1
    err = capsys.readouterr().err
    assert "test-00" in err and "trained on another route" in err
    assert (tmp_path / "o" / "rsq_q3-01.track.csv").is_file()


def test_a_recording_named_by_its_folder_dot_names_its_tracks(tmp_path, monkeypatch):
    from fusion.__main__ import _stem

    d = tmp_path / "drive7"
    d.mkdir()
    monkeypatch.chdir(d)
    assert _stem(".") == "drive7" and _stem("trip.zip") == "trip" and _stem(d / "Raw Data.csv") == "drive7"


def test_an_out_beside_the_exports_of_a_folder_is_allowed(tmp_path, rng):
    from fusion import write_phyphox
    from fusion.__main__ import _check_out_not_in_recordings

    from .conftest import make_recording

    drives = tmp_path / "drives"
    for name in ("a", "b"):
        write_phyphox(make_recording(rng, duration_s=5.0), drives / name)
    _check_out_not_in_recordings(drives / "located", [drives])      # beside the exports: fine
    with pytest.raises(ValueError, match="lies in the recording"):
        _check_out_not_in_recordings(drives / "a" / "located", [drives])


@pytest.mark.parametrize("flag", ["--resample-hz", "--lowpass-hz"])
@pytest.mark.parametrize("value", ["0", "-5", "nan"])
def test_the_pipeline_refuses_a_rate_that_is_not_one(flag, value, capsys, tmp_path):
    # before anything is simulated: a usage error that names the option
    from fusion.pipeline import main as pipeline_main

    with pytest.raises(SystemExit) as ex:
        pipeline_main(["--scenario", "car-quick", flag, value, "--out", str(tmp_path / "run")])
    assert ex.value.code == 2
    assert f"{flag} must be a positive number of Hz" in capsys.readouterr().err
