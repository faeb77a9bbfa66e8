import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fusion import PhyphoxFormatError, Recording, read_phyphox, write_phyphox
from fusion.io import DIALECTS, read_phyphox_sensor

from .conftest import make_recording, require_gyor


def _close(a, b):
    # phyphox prints 10 significant digits.
    np.testing.assert_allclose(a, b, rtol=6e-10, atol=1e-300, equal_nan=True)


@pytest.mark.parametrize("dialect", sorted(DIALECTS))
@pytest.mark.parametrize("platform", ["ios", "android"])
def test_round_trip_every_dialect(tmp_path, recording, dialect, platform):
    out = write_phyphox(recording, tmp_path / "export", dialect=dialect, platform=platform)
    back = read_phyphox(out)
    _close(back.accel_time_s, recording.accel_time_s)
    _close(back.accel_b, recording.accel_b)
    _close(back.gyro_time_s, recording.gyro_time_s)
    _close(back.gyro_b, recording.gyro_b)
    _close(back.gnss.lat_deg, recording.gnss.lat_deg)
    _close(back.gnss.speed_mps, recording.gnss.speed_mps)  # NaN written as -1 and read as NaN
    assert back.device["deviceModel"] == "TestPhone"
    assert back.start_unix_s == pytest.approx(recording.start_unix_s, abs=1e-3)


def test_written_file_looks_like_phyphox(tmp_path, recording):
    out = write_phyphox(recording, tmp_path / "e", dialect="semicolon-decimal-comma")
    text = (out / "Accelerometer.csv").read_text(encoding="utf-8")
    head, first = text.splitlines()[:2]
    assert head == '"Time (s)";"X (m/s^2)";"Y (m/s^2)";"Z (m/s^2)"'
    assert "," in first and "." not in first and ";" in first
    assert not text.endswith("\n")  # iOS style: no trailing newline
    loc = (out / "Location.csv").read_text(encoding="utf-8")
    assert "Latitude (°)" in loc and "-1,000000000E0" in loc


def test_zip_and_nested_zip(tmp_path, recording):
    z = write_phyphox(recording, tmp_path / "e.zip")
    _close(read_phyphox(z).gyro_b, recording.gyro_b)
    folder = write_phyphox(recording, tmp_path / "f")
    nested = tmp_path / "nested.zip"
    with zipfile.ZipFile(nested, "w") as zf:
        for p in folder.rglob("*"):
            if p.is_file():
                zf.write(p, "My Experiment 2026-01-03/" + str(p.relative_to(folder)))
    back = read_phyphox(nested)
    _close(back.accel_b, recording.accel_b)
    assert back.start_unix_s == pytest.approx(recording.start_unix_s, abs=1e-3)


def test_pauses_round_trip(tmp_path, rng):
    rec = make_recording(rng, pauses=[(1.5, 3.0)])
    back = read_phyphox(write_phyphox(rec, tmp_path / "p"))
    assert back.pauses == ((1.5, 3.0),)


def test_single_raw_data_csv(tmp_path):
    p = tmp_path / "Raw Data.csv"
    p.write_text('"Time (s)","Gyroscope x (rad/s)","Gyroscope y (rad/s)","Gyroscope z (rad/s)",'
                 '"Absolute (rad/s)"\n-1.411041681E-3,1.0E-2,2.0E-2,3.0E-2,3.7E-2\n'
                 '8.6E-3,NaN,2.0E-2,3.0E-2,3.7E-2', encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"Raw Data.csv: line 3: a sensor value is missing"):
        read_phyphox_sensor(p)
    p.write_text(p.read_text(encoding="utf-8").replace("NaN", "1.5E-2"), encoding="utf-8")
    kind, t, v = read_phyphox_sensor(p)
    assert kind == "gyro" and t[0] == pytest.approx(-1.411041681e-3) and v.shape == (2, 3)
    with pytest.raises(PhyphoxFormatError, match="only one sensor"):
        read_phyphox(p)


def test_repeated_time_stamps_are_merged(tmp_path, recording):
    out = write_phyphox(recording, tmp_path / "e")
    f = out / "Accelerometer.csv"
    lines = f.read_text(encoding="utf-8").split("\n")
    t = lines[5].split(",")[0]
    lines[6] = ",".join([t] + lines[6].split(",")[1:])
    f.write_text("\n".join(lines), encoding="utf-8")
    back = read_phyphox(out)
    assert back.accel_time_s.size == recording.accel_time_s.size - 1


# ------------------------------------------------------------------------ bad input
def _export(tmp_path, recording):
    return write_phyphox(recording, tmp_path / "bad")


def _edit(path: Path, fn):
    path.write_text(fn(path.read_text(encoding="utf-8")), encoding="utf-8")


def test_missing_sensor_file(tmp_path, recording):
    out = _export(tmp_path, recording)
    (out / "Gyroscope.csv").unlink()
    with pytest.raises(PhyphoxFormatError, match=r"bad: missing sensor file\(s\) for gyroscope"):
        read_phyphox(out)


def test_wrong_column_count(tmp_path, recording):
    out = _export(tmp_path, recording)
    lines = (out / "Gyroscope.csv").read_text(encoding="utf-8").split("\n")
    lines[2] += ",1.0"
    (out / "Gyroscope.csv").write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"Gyroscope.csv: line 3: expected 4 columns.*got 5"):
        read_phyphox(out)


def test_truncated_last_row(tmp_path, recording):
    out = _export(tmp_path, recording)
    _edit(out / "Accelerometer.csv", lambda s: s[: s.rfind(",")])
    with pytest.raises(PhyphoxFormatError, match=r"Accelerometer.csv: line \d+: .*truncated"):
        read_phyphox(out)


def test_text_where_a_number_belongs(tmp_path, recording):
    out = _export(tmp_path, recording)
    lines = (out / "Accelerometer.csv").read_text(encoding="utf-8").split("\n")
    lines[4] = "1.0E0,oops,2.0E0,3.0E0"
    (out / "Accelerometer.csv").write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"line 5, column 2 .*'oops' is not a number"):
        read_phyphox(out)


def test_time_running_backwards(tmp_path, recording):
    out = _export(tmp_path, recording)
    lines = (out / "Gyroscope.csv").read_text(encoding="utf-8").split("\n")
    lines[10], lines[11] = lines[11], lines[10]
    (out / "Gyroscope.csv").write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"Gyroscope.csv: line 12: time runs backwards"):
        read_phyphox(out)


def test_empty_file_and_header_only(tmp_path, recording):
    out = _export(tmp_path, recording)
    (out / "Accelerometer.csv").write_text("", encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"Accelerometer.csv: the file is empty"):
        read_phyphox(out)
    (out / "Accelerometer.csv").write_text('"Time (s)","X (m/s^2)","Y (m/s^2)","Z (m/s^2)"',
                                           encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"header but no data rows"):
        read_phyphox(out)


def test_zip_without_export(tmp_path):
    z = tmp_path / "empty.zip"
    with zipfile.ZipFile(z, "w") as zf:
        zf.writestr("notes.txt", "hello")
    with pytest.raises(PhyphoxFormatError, match=r"empty.zip: holds no phyphox export"):
        read_phyphox(z)


def test_missing_path(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        read_phyphox(tmp_path / "nope")


def test_reader_never_writes(tmp_path, recording):
    out = _export(tmp_path, recording)
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.rglob("*") if p.is_file()}
    read_phyphox(out)
    after = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.rglob("*") if p.is_file()}
    assert before == after


def test_writer_refuses_to_overwrite(tmp_path, recording):
    out = _export(tmp_path, recording)
    with pytest.raises(FileExistsError, match="already exists"):
        write_phyphox(recording, out)


# ------------------------------------------------------------------------ property
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(values=st.lists(st.tuples(finite, finite, finite), min_size=2, max_size=30),
       dialect=st.sampled_from(sorted(DIALECTS)),
       t0=st.floats(min_value=-0.01, max_value=100.0))
def test_round_trip_property(tmp_path_factory, values, dialect, t0):
    v = np.asarray(values)
    t = t0 + 0.01 * np.arange(len(v))
    rec = Recording(t, v, t, -v)
    back = read_phyphox(write_phyphox(rec, tmp_path_factory.mktemp("h") / "x", dialect=dialect),
                        check_plausible=False)
    _close(back.accel_b, v)
    _close(back.gyro_b, -v)
    _close(back.accel_time_s, t)


# ------------------------------------------------------------------------ real files
def test_real_gyor_recordings():
    root = require_gyor()
    expected = {"rsq_q1-00": 632, "rsq_q2-00": 188, "rsq_q2-01": 374, "rsq_q3-01": 108, "test-00": 409}
    for name, dur in expected.items():
        rec = read_phyphox(root / name)
        assert rec.duration_s == pytest.approx(dur, abs=1.5)
        assert rec.accel_rate_hz == pytest.approx(99.6, abs=0.3)
        assert rec.gyro_rate_hz == pytest.approx(99.6, abs=0.3)
        # sample counts: about one per 10.04 ms (a few repeated stamps are merged)
        assert rec.accel_time_s.size == pytest.approx(dur * 99.6, rel=0.01)
        gap = np.median(np.diff(rec.gnss.time_s))
        assert gap == pytest.approx(1.0, abs=0.01)
        assert np.median(np.linalg.norm(rec.accel_b, axis=1)) == pytest.approx(9.81, abs=0.15)
        assert np.isnan(rec.gnss.speed_mps).any()  # -1 read as missing


def test_degrade_low_passes_and_resamples_and_keeps_the_gnss():
    # fusion.io.recording.degrade: a lesser phone or logger (the pipeline's --lowpass-hz and
    # --resample-hz, the real-export benchmark's variants): a 2.5 Hz vibration survives a
    # resampling to 10 Hz but not a 1 Hz low-pass, 0.3 Hz driving stays; the rate is the one
    # asked for; the GNSS is as it was; a higher rate or a low-pass beyond the band is refused
    from fusion.io.recording import GnssTrack, degrade

    t = np.arange(0.0, 60.0, 1 / 100.0)
    acc = np.column_stack([np.sin(2 * np.pi * 0.3 * t), np.sin(2 * np.pi * 2.5 * t), 9.81 + 0 * t])
    tg = np.arange(0.0, 60.0, 1.0)
    gnss = GnssTrack(tg, 47.0 + 1e-5 * tg, 17.0 + 0 * tg, 100.0 + 0 * tg, 1.0 + 0 * tg, 0 * tg, 3.0 + 0 * tg,
                     5.0 + 0 * tg)
    rec = Recording(t, acc, t, 0.1 * acc, gnss, source="drive.zip")
    assert degrade(rec) is rec
    inner = slice(50, -50)
    only = degrade(rec, rate_hz=10.0)
    assert np.std(only.accel_b[inner, 1]) > 0.5            # 2.5 Hz is inside a 10 Hz rate's band
    low = degrade(rec, rate_hz=10.0, lowpass_hz=1.0)
    assert low.accel_rate_hz == pytest.approx(10.0, rel=1e-3) and low.gyro_rate_hz == pytest.approx(10.0, rel=1e-3)
    assert np.std(low.accel_b[inner, 1]) < 0.01
    np.testing.assert_allclose(low.accel_b[inner, 0], np.sin(2 * np.pi * 0.3 * low.accel_time_s[inner]), atol=0.02)
    np.testing.assert_allclose(low.gyro_b, 0.1 * low.accel_b, atol=1e-9)
    assert low.gnss is gnss and low.source == "drive.zip"
    with pytest.raises(ValueError, match=r"drive.zip: cannot resample to 200.0 Hz"):
        degrade(rec, rate_hz=200.0)
    with pytest.raises(ValueError, match=r"drive.zip: cannot low-pass at 50.0 Hz"):
        degrade(rec, lowpass_hz=50.0)


def test_aligned_low_passes_before_the_rate_drops():
    # a 40 Hz vibration sampled at 200 Hz folds onto 10 Hz at a 50 Hz clock when the
    # samples are only interpolated; aligned() filters it out first, and keeps 1 Hz driving
    t = np.arange(0.0, 20.0, 1 / 200.0)
    acc = np.column_stack([np.sin(2 * np.pi * 1.0 * t), np.sin(2 * np.pi * 40.0 * t), 9.81 + 0 * t])
    rec = Recording(t, acc, t, 0.1 * acc)
    low, raw = rec.aligned(50.0), rec.aligned(50.0, antialias=False)
    inner = slice(100, -100)                           # away from the filter's ends
    assert np.std(raw.accel_b[inner, 1]) > 0.5         # the fold: most of the tone's power
    assert np.std(low.accel_b[inner, 1]) < 0.01
    np.testing.assert_allclose(low.accel_b[inner, 0], np.sin(2 * np.pi * 1.0 * low.time_s[inner]), atol=0.01)
    np.testing.assert_allclose(low.gyro_b, 0.1 * low.accel_b, atol=1e-12)
    # a span is filtered on its own (with room at its ends), as the same span of the whole
    part = rec.aligned(50.0, t0_s=5.0, t1_s=9.0)
    k = np.searchsorted(low.time_s, part.time_s[0] - 1e-9)
    np.testing.assert_allclose(part.accel_b, low.accel_b[k:k + part.time_s.size], atol=1e-6)
    # a pause does not change the stream's rate (a 120 Hz tone at 400 Hz, no samples 10-50 s)
    tg = np.arange(0.0, 60.0, 1 / 400.0)
    tg = tg[(tg < 10.0) | (tg > 50.0)]
    tone = np.column_stack([np.sin(2 * np.pi * 120.0 * tg)] * 3)
    paused = Recording(tg, tone + [0, 0, 9.81], tg, tone)
    g = paused.aligned(100.0).gyro_b
    t100 = paused.aligned(100.0).time_s
    away = ((t100 > 1.0) & (t100 < 9.0)) | ((t100 > 51.0) & (t100 < 59.0))   # where there are samples
    assert np.std(g[away, 0]) < 0.01
    # at the stream's own rate nothing is filtered
    same = rec.aligned(200.0)
    np.testing.assert_array_equal(same.accel_b, rec.aligned(200.0, antialias=False).accel_b)
