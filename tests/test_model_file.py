"""Saved models are checked on load; save does not overwrite; the CLI names and skips bad
input and never loses a result."""
import json
import shutil

import numpy as np
import pytest

from fusion import RoutePositioner
from fusion.__main__ import main


@pytest.fixture(scope="module")
def saved(tiny_campaign, tmp_path_factory):
    from segmentors import ForestSegmentor

    c = tiny_campaign
    tr = c.split("train")
    pos = RoutePositioner(c.route, ForestSegmentor(n_estimators=20, n_jobs=2, random_state=0), n_segments=7)
    pos.fit([c.recording(d) for d in tr], [c.truth(d) for d in tr])
    path = tmp_path_factory.mktemp("model") / "m"
    pos.save(path)
    return path


def _copy(saved, tmp_path):
    dst = tmp_path / "m"
    shutil.copytree(saved, dst)
    return dst


def _edit(folder, fn):
    mf = folder / "positioner.json"
    meta = json.loads(mf.read_text())
    fn(meta)
    mf.write_text(json.dumps(meta))


@pytest.mark.parametrize("edit, match", [
    (lambda m: m.pop("class_prior"), r"missing key\(s\) \['class_prior'\]"),
    (lambda m: m.update(extra=1), r"unknown key\(s\) \['extra'\]"),
    (lambda m: m.update(format=99), r"format 99 is not supported"),
    (lambda m: m.update(class_prior=[float("inf")] * len(m["class_prior"])), r"class_prior' must hold finite"),
    (lambda m: m.update(class_prior=[0.0] * len(m["class_prior"])), r"class_prior' must hold finite positive"),
    (lambda m: m.update(class_prior=m["class_prior"][:-1]), r"class_prior' has \d+ entries but the model has"),
    (lambda m: m["config"].update(n_segments=m["config"]["n_segments"] + 3), r"class_prior' has \d+ entries"),
    (lambda m: m["config"]["hmm"].update(emission_power=-1), r"config.hmm.*emission_power must be positive"),
    (lambda m: m["config"]["hmm"].update(bogus=1), r"unknown key\(s\) \['config.hmm.bogus'\]"),
    (lambda m: m["config"].update(n_segments="40"), r"config.n_segments' is '40', expected a int"),
    (lambda m: m.update(segmentor="Evil"), r"'segmentor' is 'Evil'"),
    (lambda m: m.update(segmentor_file="../../etc/passwd"), r"'segmentor_file' is '../../etc/passwd'"),
    (lambda m: m.update(route_fingerprint="0" * 16), r"route.csv: does not match the route fingerprint"),
    (lambda m: m.update(speed_scale=5.0), r"speed_scale must be a number in"),
    (lambda m: m.update(speed_scale_spread=-0.1), r"speed_scale_spread must be a number in"),
    (lambda m: m["vibration_map"].update(values=m["vibration_map"]["values"][:-5]), r"vibration_map does not fit"),
    (lambda m: m["vibration_map"].pop("cell_m"), r"vibration_map is damaged"),
    (lambda m: m.update(train_rate_hz=0.0), r"train_rate_hz must be a rate in 1..10000 Hz"),
    (lambda m: m.update(train_rate_hz="100"), r"key 'train_rate_hz' has a str"),
    (lambda m: m.update(train_rate_hz=True), r"key 'train_rate_hz' has a bool"),
    (lambda m: m.update(train_rate_hz=float("nan")), r"train_rate_hz must be a rate in 1..10000 Hz"),
    (lambda m: m.update(train_rate_hz=float("inf")), r"train_rate_hz must be a rate in 1..10000 Hz"),
])
def test_load_names_the_file_and_the_key(saved, tmp_path, edit, match):
    m = _copy(saved, tmp_path)
    _edit(m, edit)
    with pytest.raises(ValueError, match=match) as ei:
        RoutePositioner.load(m)
    assert "positioner.json" in str(ei.value) or "route.csv" in str(ei.value)


def test_load_damaged_files(saved, tmp_path):
    rng = np.random.default_rng(0)
    m = _copy(saved, tmp_path)
    (m / "positioner.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"positioner.json: invalid JSON at line 1"):
        RoutePositioner.load(m)
    m = _copy(saved, tmp_path / "b")
    lines = (m / "route.csv").read_text().splitlines()
    (m / "route.csv").write_text("\n".join(lines[: len(lines) // 2]))   # cut to half
    with pytest.raises(ValueError, match=r"route.csv: does not match the route fingerprint"):
        RoutePositioner.load(m)
    (m / "route.csv").write_bytes(rng.bytes(500))
    with pytest.raises(ValueError, match=r"route.csv"):
        RoutePositioner.load(m)
    m = _copy(saved, tmp_path / "c")
    seg = next(p for p in m.iterdir() if p.name.startswith("segmentor."))
    seg.write_bytes(rng.bytes(2000))
    with pytest.raises(ValueError, match=r"segmentor\.\w+: does not match the digest saved in positioner.json"):
        RoutePositioner.load(m)
    _edit(m, lambda meta: meta.pop("segmentor_sha1"))        # without the digest: the load itself refuses
    with pytest.raises(ValueError, match=r"segmentor\.\w+: cannot be loaded"):
        RoutePositioner.load(m)


def test_save_does_not_overwrite(saved, tmp_path):
    m = _copy(saved, tmp_path)
    pos = RoutePositioner.load(m)
    with pytest.raises(FileExistsError, match=r"already holds a model.*overwrite=True"):
        pos.save(m)
    pos.save(m, overwrite=True)
    assert RoutePositioner.load(m).config == pos.config


def test_cli_refuses_bad_numbers_and_paths(tiny_campaign, tmp_path, capsys):
    rec = str(tiny_campaign.root / tiny_campaign.split("train")[0].export)
    for bad in (["--segments", "0"], ["--epochs", "-1"], ["--epochs", "0"]):
        with pytest.raises(SystemExit) as ei:
            main(["train", "--quiet", "--out", str(tmp_path / "m"), *bad, rec])
        assert ei.value.code == 2
        assert "must be at least 1" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["train", "--quiet", "--out", str(f), rec]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err


def test_cli_batch_with_hostile_files(saved, tiny_campaign, tmp_path, capsys):
    test = [tiny_campaign.root / d.export for d in tiny_campaign.split("test")]
    crc = tmp_path / "crc.zip"
    crc.write_bytes(b"PK\x03\x04" + bytes(200))
    two = tmp_path / "two"
    shutil.copytree(test[0], two / "A")
    shutil.copytree(test[1], two / "B")
    out = tmp_path / "located"
    rc = main(["locate", "--quiet", "--model", str(saved), "--out", str(out), str(crc), str(test[0]), str(two)])
    err = capsys.readouterr().err
    assert rc == 1 and "Traceback" not in err and "crc.zip" in err
    s = json.loads((out / "summary.json").read_text())
    assert set(s["recordings"]) == {test[0].name, "two-A", "two-B"}
    assert [f["recording"] for f in s["failures"]] == [str(crc)]
    # a later run into the same folder adds to the summary, never loses the earlier results
    other = tmp_path / "other"
    shutil.copytree(test[1], other)
    assert main(["locate", "--quiet", "--model", str(saved), "--out", str(out), str(other)]) == 0
    s2 = json.loads((out / "summary.json").read_text())
    assert set(s2["recordings"]) == {test[0].name, "two-A", "two-B", "other"}
    assert [f["recording"] for f in s2["failures"]] == [str(crc)]
    # a model folder that is not one: an error, no traceback
    assert main(["locate", "--quiet", "--model", str(tmp_path), "--out", str(tmp_path / "x"), str(other)]) == 2
    assert "no positioner.json" in capsys.readouterr().err


def test_locate_writes_geojson(saved, tiny_campaign, tmp_path):
    import json as _json

    test = tiny_campaign.root / tiny_campaign.split("test")[0].export
    out = tmp_path / "g"
    assert main(["locate", "--quiet", "--format", "csv,geojson", "--model", str(saved), "--out", str(out),
                 str(test)]) == 0
    gj = _json.loads((out / f"{test.name}.geojson").read_text())
    assert gj["type"] == "FeatureCollection"
    fixes = [f for f in gj["features"] if f["properties"]["kind"] == "fix"]
    bands = [f for f in gj["features"] if f["properties"]["kind"] == "band"]
    assert len(fixes) == len(bands) > 10
    tr = np.genfromtxt(out / f"{test.name}.track.csv", delimiter=",", names=True)
    np.testing.assert_allclose([f["properties"]["s_m"] for f in fixes], tr["s_m"], atol=1e-5)
    lon, lat = fixes[3]["geometry"]["coordinates"]
    assert lat == pytest.approx(tr["lat_deg"][3], abs=1e-6) and lon == pytest.approx(tr["lon_deg"][3], abs=1e-6)
    b = bands[3]["properties"]
    p = fixes[3]["properties"]
    # the fix at the posterior median, its band about the mean
    assert b["from_m"] == pytest.approx(max(0.0, p["s_mean_m"] - 2 * p["s_sd_m"]))
    length = RoutePositioner.load(saved).route.length_m
    assert b["to_m"] == pytest.approx(min(length, p["s_mean_m"] + 2 * p["s_sd_m"]))
    assert p["s_m"] == pytest.approx(tr["s_m"][3], abs=1e-5) and p["s_mean_m"] == pytest.approx(tr["s_mean_m"][3], abs=1e-5)
    assert len(bands[3]["geometry"]["coordinates"]) >= 2
    # the chance of being on the route, per fix, as in the CSV
    on = [f["properties"]["on_route_prob"] for f in fixes]
    assert all(0.0 <= x <= 1.0 for x in on)
    np.testing.assert_allclose(on, tr["on_route_prob"], atol=1e-5)
    assert main(["locate", "--quiet", "--format", "kml", "--model", str(saved), "--out", str(out), str(test)]) == 2


def test_benchmark_on_a_folder_of_own_drives(tiny_campaign, tmp_path, capsys):
    # a folder of exports only (no truth, no manifest), as a user has: leave-one-drive-out
    from fusion.benchmark.own_drives import run

    data = tmp_path / "mydrives"
    for d in tiny_campaign.drives[:4]:
        shutil.copytree(tiny_campaign.root / d.export, data / d.drive_id)
    (data / "notes.txt").write_text("not an export")
    bad = data / "broken.zip"
    bad.write_bytes(b"PK\x03\x04 not really")
    before = sorted(p.name for p in data.iterdir())
    # a report folder inside the exports' folder is refused before anything runs
    for inside in (data, data / "report"):
        with pytest.raises(ValueError, match=r"report folder would lie inside the folder of exports"):
            run(data, n_segments=7, out_dir=inside, progress=False)
    assert sorted(p.name for p in data.iterdir()) == before
    from fusion.benchmark.__main__ import main as bench_main

    assert bench_main(["positioning", "--data", str(data), "--out", str(data / "mine.json")]) == 2
    assert "report folder would lie inside the folder of exports" in capsys.readouterr().err
    assert bench_main(["positioning", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "x.json")]) == 2
    assert "no such folder of phyphox exports" in capsys.readouterr().err
    assert sorted(p.name for p in data.iterdir()) == before
    res = run(data, n_segments=7, out_dir=tmp_path / "out", progress=False)
    assert sorted(p.name for p in data.iterdir()) == before
    assert len(res["folds"]) == 4 and all(len(f["test"]) == 1 for f in res["folds"])
    assert all(set(f["test"]).isdisjoint(f["train"] + f["tune"]) for f in res["folds"])
    assert any("broken.zip" in p for p in res["problems"])
    s = res["summary"]
    assert {"paper", "hmm", "fused", "smoothed", "const_speed"} <= set(s)
    assert s["fused"]["mean_m"] < s["raw"]["mean_m"]
    assert "reference: each drive's own GNSS" in res["title"]
    assert (tmp_path / "out" / "report.json").is_file() and (tmp_path / "out" / "error_cdf.png").is_file()


@pytest.mark.parametrize("old,why", [(2, r"quasi-static blocks"), (3, r"quasi-static blocks"),
                                     (4, r"likelihood ratio learned with the vibration map")])
def test_a_model_of_an_older_format_is_refused_with_the_reason(saved, tmp_path, old, why):
    # formats 2 and 3 were trained on windows whose gravity came from each sample's norm:
    # their segmentor would see other features now; format 4 tuned its road-profile weight
    # for another likelihood. They are refused, not half-used
    m = _copy(saved, tmp_path)
    _edit(m, lambda meta: meta.update(format=old))
    with pytest.raises(ValueError, match=rf"positioner.json: format {old} is no longer read: .*{why}"
                                         r".*train the model again"):
        RoutePositioner.load(m)


def test_a_recording_with_a_narrower_band_than_the_training_drives_is_warned_about(saved, tiny_campaign):
    # trained on the simulator's phones (100 Hz or more); a drive at 10 Hz keeps vibration to
    # 5 Hz only: located, with a RateWarning that names it, its rate and the training rate
    import warnings

    from fusion import OnlineLocator, RateWarning
    from fusion.io.recording import degrade

    pos = RoutePositioner.load(saved)
    assert pos.train_rate_hz_ >= 90.0
    rec = tiny_campaign.recording(tiny_campaign.split("test")[0])
    low = degrade(rec, rate_hz=10.0)
    with pytest.warns(RateWarning, match=r"sampled at 10.0 Hz, so its vibration stops at 5.0 Hz, .* "
                                         r"learned vibration up to 10.0 Hz"):
        assert len(pos.locate(low)) > 0
    with pytest.warns(RateWarning, match=r"sampled at 10.0 Hz"):
        OnlineLocator(pos, 10.0)
    # the training rate and above, or a band 20 % narrower at most (16 Hz: 8 Hz), say nothing
    with warnings.catch_warnings():
        warnings.simplefilter("error", RateWarning)
        pos.check_rate(rec.accel_rate_hz)
        pos.check_rate(16.0)
        pos.check_rate(50.0)
    # a model saved before the training rate was kept says nothing either
    m = saved.parent / "no_rate"
    shutil.copytree(saved, m)
    _edit(m, lambda meta: meta.pop("train_rate_hz"))
    old = RoutePositioner.load(m)
    assert old.train_rate_hz_ is None
    with warnings.catch_warnings():
        warnings.simplefilter("error", RateWarning)
        old.check_rate(10.0)
