"""Hostile inputs to the reader: each gives a documented error naming the file, or a
recording with a warning; none is combined with another, none is modified."""
import os
import shutil
import warnings
import zipfile

import numpy as np
import pytest

from fusion import PhyphoxFormatError, PhyphoxWarning, Recording, find_exports, read_phyphox, write_phyphox

from .conftest import make_recording


@pytest.fixture
def export(tmp_path, rng):
    return write_phyphox(make_recording(rng, duration_s=20.0), tmp_path / "drive")


def _zip(folder, path, *, compression=zipfile.ZIP_DEFLATED):
    with zipfile.ZipFile(path, "w", compression=compression) as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(folder).as_posix())
    return path


def _rewrite(path, name, fn):
    f = path / name
    f.write_text(fn(f.read_text(encoding="utf-8")), encoding="utf-8")


def test_empty_path_and_special_files(tmp_path):
    with pytest.raises(PhyphoxFormatError, match="an empty path"):
        read_phyphox("")
    fifo = tmp_path / "f.zip"
    os.mkfifo(fifo)
    with pytest.raises(PhyphoxFormatError, match="not a regular file or folder"):
        read_phyphox(fifo)   # must not block


def test_damaged_zips(tmp_path, export):
    z = _zip(export, tmp_path / "ok.zip")
    assert read_phyphox(z).accel_b.shape[1] == 3
    data = z.read_bytes()
    trunc = tmp_path / "trunc.zip"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(PhyphoxFormatError, match=r"trunc.zip: a truncated or damaged zip"):
        read_phyphox(trunc)
    # a flipped byte inside a compressed member: a CRC or zlib error, named with the member
    bad = bytearray(data)
    info = zipfile.ZipFile(z).getinfo("Accelerometer.csv")
    bad[info.header_offset + 30 + len(info.filename) + 40] ^= 0xFF
    crc = tmp_path / "crc.zip"
    crc.write_bytes(bytes(bad))
    with pytest.raises(PhyphoxFormatError, match=r"crc.zip!Accelerometer.csv: cannot be read from the zip"):
        read_phyphox(crc)
    # an unknown compression method (the method field of the member's local and central headers)
    odd = bytearray(data)
    odd[info.header_offset + 8:info.header_offset + 10] = (99).to_bytes(2, "little")
    cdir = data.find(b"PK\x01\x02")
    while cdir >= 0:
        name_len = int.from_bytes(data[cdir + 28:cdir + 30], "little")
        if data[cdir + 46:cdir + 46 + name_len] == b"Accelerometer.csv":
            odd[cdir + 10:cdir + 12] = (99).to_bytes(2, "little")
        cdir = data.find(b"PK\x01\x02", cdir + 4)
    meth = tmp_path / "method.zip"
    meth.write_bytes(bytes(odd))
    with pytest.raises(PhyphoxFormatError, match=r"method.zip!Accelerometer.csv: .*compression"):
        read_phyphox(meth)


def test_size_limit_is_named(tmp_path, export):
    with pytest.raises(PhyphoxFormatError, match=r"larger than the limit of 1000 bytes"):
        read_phyphox(export, max_file_bytes=1000)
    with pytest.raises(PhyphoxFormatError, match=r"larger than the limit of 1000 bytes"):
        read_phyphox(_zip(export, tmp_path / "e.zip"), max_file_bytes=1000)


def test_huge_header_field(export):
    _rewrite(export, "Accelerometer.csv", lambda t: '"' + "x" * 200_000 + '",' + t)
    with pytest.raises(PhyphoxFormatError, match=r"Accelerometer.csv: line 1: the header is \d+ characters"):
        read_phyphox(export)


def test_several_exports_are_never_combined(tmp_path, rng):
    root = tmp_path / "two"
    a = write_phyphox(make_recording(rng, duration_s=20.0), root / "A")
    write_phyphox(make_recording(rng, duration_s=20.0), root / "B")
    assert find_exports(root) == ["A/", "B/"]
    with pytest.raises(PhyphoxFormatError, match=r"holds sensor files in 2 folders.*A/.*B/.*never combined"):
        read_phyphox(root)
    z = _zip(root, tmp_path / "two.zip")
    with pytest.raises(PhyphoxFormatError, match=r"2 folders"):
        read_phyphox(z)
    one = read_phyphox(z, export="A/")
    np.testing.assert_allclose(one.accel_b, read_phyphox(a).accel_b)
    # a parent of an export without a gyroscope and of a complete one
    (root / "B" / "Gyroscope.csv").unlink()
    with pytest.raises(PhyphoxFormatError, match=r"2 folders"):
        read_phyphox(root)
    with pytest.raises(PhyphoxFormatError, match=r"export B/\): missing sensor file\(s\) for gyroscope"):
        read_phyphox(root, export="B")


def test_a_stale_backup_inside_an_export_is_refused(export, rng):
    backup = write_phyphox(make_recording(rng, duration_s=20.0), export / "0_backup")
    (backup / "Gyroscope.csv").unlink()
    with pytest.raises(PhyphoxFormatError, match=r"\./ \(Accelerometer.csv, Gyroscope.csv\); 0_backup/"):
        read_phyphox(export)
    rec = read_phyphox(export, export="")
    assert rec.gyro_b.shape[0] > 0


def test_macos_resource_forks_are_ignored(tmp_path, export):
    (export / "__MACOSX").mkdir()
    (export / "__MACOSX" / "._Accelerometer.csv").write_bytes(b"\x00\x05\x16\x07junk")
    assert read_phyphox(export).accel_b.shape[1] == 3


@pytest.mark.parametrize("mutate, why", [
    (lambda t: t.splitlines()[0], "no data rows"),                  # header only: a drive with no fix
    (lambda t: t.replace("6.5", "6.x", 1), "is not a number"),      # one bad character in an unused column
    (lambda t: t[: len(t) // 2].rsplit(",", 2)[0], "malformed"),     # truncated mid-row
    (lambda t: "garbage", "no column separator"),
])
def test_broken_location_gives_a_recording_without_or_with_fewer_fixes(export, mutate, why):
    _rewrite(export, "Location.csv", mutate)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        rec = read_phyphox(export)
    msgs = [str(x.message) for x in w if issubclass(x.category, PhyphoxWarning)]
    assert msgs and all("Location.csv" in m for m in msgs), msgs
    assert any(why in m for m in msgs), msgs
    assert rec.accel_b.shape[0] > 0


def test_clock_jumps_and_absurd_times(export):
    acc = (export / "Accelerometer.csv").read_text(encoding="utf-8").splitlines()
    head, rows = acc[0], acc[1:]

    def shifted(i0, dt):
        out = []
        for i, r in enumerate(rows):
            f = r.split(",")
            t = float(f[0]) + (dt if i >= i0 else 0.0)
            out.append(",".join([repr(t)] + f[1:]))
        return "\n".join([head] + out)

    (export / "Accelerometer.csv").write_text(shifted(500, 1e4), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"Accelerometer.csv: line 502: the clock jumps by 1e\+04 s"):
        read_phyphox(export)
    (export / "Accelerometer.csv").write_text(shifted(0, 1e12), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"times reach 1e\+12 s"):
        read_phyphox(export)


def _scaled(export, name, factor, row=None, value=None):
    lines = (export / name).read_text(encoding="utf-8").splitlines()
    out = [lines[0]]
    for i, r in enumerate(lines[1:]):
        f = r.split(",")
        vals = [float(x) * factor for x in f[1:]]
        if row is not None and i == row:
            vals[0] = value
        out.append(",".join([f[0]] + [repr(v) for v in vals]))
    (export / name).write_text("\n".join(out), encoding="utf-8")


def test_units_of_g_and_degrees_are_named(export):
    keep = (export / "Accelerometer.csv").read_text(encoding="utf-8")
    _scaled(export, "Accelerometer.csv", 1 / 9.80665)
    with pytest.raises(PhyphoxFormatError, match=r"Accelerometer.csv: .*looks like units of g"):
        read_phyphox(export)
    (export / "Accelerometer.csv").write_text(keep, encoding="utf-8")
    _scaled(export, "Gyroscope.csv", 180 / np.pi)          # the same rates in deg/s
    with pytest.raises(PhyphoxFormatError, match=r"Gyroscope.csv: .*looks like degrees per second"):
        read_phyphox(export)


def test_one_impossible_sample_is_repaired_with_a_warning(export):
    _scaled(export, "Accelerometer.csv", 1.0, row=700, value=1e6)
    with pytest.warns(PhyphoxWarning, match=r"Accelerometer.csv: line 702: 1 impossible sample"):
        rec = read_phyphox(export)
    assert np.abs(rec.accel_b).max() < 50.0
    _scaled(export, "Gyroscope.csv", 1.0, row=5, value=1e308)
    with pytest.warns(PhyphoxWarning, match=r"Gyroscope.csv: line 7"):
        read_phyphox(export)


def test_many_impossible_samples_are_refused(export):
    lines = (export / "Accelerometer.csv").read_text(encoding="utf-8").splitlines()
    for i in range(1, 200, 3):
        f = lines[i].split(",")
        lines[i] = ",".join([f[0], "1e6"] + f[2:])
    (export / "Accelerometer.csv").write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"samples exceed 196 m/s²"):
        read_phyphox(export)


def test_reading_never_modifies_the_files(tmp_path, export):
    z = _zip(export, tmp_path / "e.zip")
    before = z.read_bytes()
    read_phyphox(z)
    shutil.copy(z, tmp_path / "copy.zip")
    assert z.read_bytes() == before
    assert isinstance(read_phyphox(tmp_path / "copy.zip"), Recording)


def test_aligning_an_absurd_clock_is_refused(rng):
    # built through the API (the reader already refuses such a clock): no 747 GiB allocation
    rec = make_recording(rng, duration_s=5.0)
    far = Recording(np.concatenate([rec.accel_time_s, [1e9]]), np.vstack([rec.accel_b, [[0, 0, 9.8]]]),
                    np.concatenate([rec.gyro_time_s, [1e9]]), np.vstack([rec.gyro_b, [[0, 0, 0]]]), source="far.zip")
    with pytest.raises(ValueError, match=r"would make \d+ samples .* in far.zip"):
        far.aligned(100.0)


def test_one_sample_and_non_overlapping_streams(export):
    keep = (export / "Gyroscope.csv").read_text(encoding="utf-8")
    lines = keep.splitlines()
    (export / "Gyroscope.csv").write_text("\n".join(lines[:2]), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"Gyroscope.csv: 1 sample\(s\)"):
        read_phyphox(export)
    shifted = [lines[0]] + [",".join([repr(float(r.split(",")[0]) + 1000.0)] + r.split(",")[1:]) for r in lines[1:]]
    (export / "Gyroscope.csv").write_text("\n".join(shifted), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"overlap for 0.000 s .*not one recording"):
        read_phyphox(export)
    # the gyroscope of a shorter recording in the folder: refused, not cut to the common span
    t_end = float(lines[-1].split(",")[0])
    short = [r for r in lines[1:] if float(r.split(",")[0]) < 0.7 * t_end]
    (export / "Gyroscope.csv").write_text("\n".join([lines[0]] + short), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"Gyroscope.csv: .* stop \d+\.\d\d s apart .*two recordings"):
        read_phyphox(export)
    # a sensor that starts half a second late, as real gyroscopes do by 0.15 s: read
    late = [r for r in lines[1:] if float(r.split(",")[0]) > 0.5]
    (export / "Gyroscope.csv").write_text("\n".join([lines[0]] + late), encoding="utf-8")
    assert read_phyphox(export).gyro_time_s[0] > 0.5


def test_two_tables_of_one_sensor_in_an_export_are_refused(export):
    # 'Accelerometer.csv' and 'Acceleration.csv' side by side, both with gravity: which is
    # this recording's is not known, so neither is taken
    acc = (export / "Accelerometer.csv").read_text(encoding="utf-8")
    (export / "Acceleration.csv").write_text(acc, encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"2 files could each be the accelerometer "
                                                 r"\(Acceleration.csv, Accelerometer.csv\).*two recordings"):
        read_phyphox(export)
    # one of them a linear acceleration (its header says so): one recording, read
    head, rest = acc.split("\n", 1)
    linear = head.replace("Acceleration x", "Linear Acceleration x").replace("Acceleration y", "Linear Acceleration y") \
        .replace("Acceleration z", "Linear Acceleration z") if "Acceleration x" in head else \
        '"Time (s)","Linear Acceleration x (m/s^2)","Linear Acceleration y (m/s^2)","Linear Acceleration z (m/s^2)"'
    (export / "Acceleration.csv").write_text(linear + "\n" + rest, encoding="utf-8")
    rec = read_phyphox(export)
    np.testing.assert_allclose(np.linalg.norm(rec.accel_b, axis=1).mean(), 9.8, atol=0.5)
    # two location files: read without GNSS, with a warning that says why
    (export / "Acceleration.csv").unlink()
    if (export / "Location.csv").is_file():
        shutil.copy(export / "Location.csv", export / "GPS.csv")
        with pytest.warns(PhyphoxWarning, match=r"2 location files \(GPS.csv, Location.csv\).*without GNSS"):
            assert read_phyphox(export).gnss is None


def test_fixes_on_another_clock_are_dropped_with_a_warning(export):
    loc = export / "Location.csv"
    lines = loc.read_text(encoding="utf-8").splitlines()
    shifted = [lines[0]] + [",".join([repr(float(r.split(",")[0]) + 1000.0)] + r.split(",")[1:]) for r in lines[1:]]
    loc.write_text("\n".join(shifted), encoding="utf-8")
    with pytest.warns(PhyphoxWarning, match=r"Location.csv: the fixes \(10\d\d.\d-10\d\d.\d s\) lie wholly "
                                            r"outside the IMU's .* read without GNSS"):
        assert read_phyphox(export).gnss is None


def test_sensors_that_start_apart_are_read_when_plausibility_checks_are_off(export):
    lines = (export / "Gyroscope.csv").read_text(encoding="utf-8").splitlines()
    t_end = float(lines[-1].split(",")[0])
    (export / "Gyroscope.csv").write_text("\n".join([lines[0]] + [r for r in lines[1:]
                                                                 if float(r.split(",")[0]) < 0.6 * t_end]),
                                          encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"start 0.00 s and stop \d+\.\d\d s apart"):
        read_phyphox(export)
    assert read_phyphox(export, check_plausible=False).gyro_time_s[-1] < 0.6 * t_end


def test_overwriting_an_export_leaves_no_stale_file(tmp_path, rng):
    with_gnss = make_recording(rng, duration_s=20.0)
    out = write_phyphox(with_gnss, tmp_path / "e")
    no_gnss = make_recording(rng, duration_s=20.0, gnss=False)
    write_phyphox(no_gnss, out, overwrite=True)
    assert read_phyphox(out).gnss is None


def test_times_rounded_by_a_spreadsheet_are_refused(export):
    # Excel's "General" format writes 1.23E+02: most rows then repeat the time before them, and
    # averaging them merged 10801 samples into 1905 with no word (a real export, a helper's audit)
    def rounded(text):
        head, *rows = text.splitlines()
        return "\n".join([head] + [f"{float(r.split(',', 1)[0]):.2E}," + r.split(",", 1)[1] for r in rows])

    _rewrite(export, "Accelerometer.csv", rounded)
    with pytest.raises(PhyphoxFormatError, match=r"Accelerometer\.csv: \d+ of \d+ rows repeat the time"):
        read_phyphox(export)


def test_a_last_line_cut_in_its_number_is_dropped(export):
    good = read_phyphox(export)
    # the copy stopped three characters early: "-2.634155005E-2" became "-2.634155005"
    _rewrite(export, "Gyroscope.csv", lambda t: t.rstrip("\n")[:-3])
    with pytest.warns(PhyphoxWarning, match=r"Gyroscope\.csv: line \d+: the last line is cut off"):
        rec = read_phyphox(export)
    np.testing.assert_array_equal(rec.gyro_b, good.gyro_b[:-1])
    # a whole last line without its newline is data (iOS files may lack it)
    _rewrite(export, "Accelerometer.csv", lambda t: t.rstrip("\n"))
    with pytest.warns(PhyphoxWarning, match="Gyroscope"):
        np.testing.assert_array_equal(read_phyphox(export).accel_b, good.accel_b)


def test_columns_are_taken_by_their_axis_names(export):
    good = read_phyphox(export)

    def permuted(text):
        rows = [r.split(",") for r in text.splitlines()]
        return "\n".join(",".join([r[0], r[3], r[1], r[2]]) for r in rows)

    _rewrite(export, "Accelerometer.csv", permuted)            # "Time (s)","Z","X","Y"
    np.testing.assert_array_equal(read_phyphox(export).accel_b, good.accel_b)
    # an Absolute column where an axis belongs, and a time not in seconds, are refused
    _rewrite(export, "Gyroscope.csv", lambda t: t.replace('"X (rad/s)"', '"Absolute (rad/s)"', 1))
    with pytest.raises(PhyphoxFormatError, match=r"Gyroscope\.csv: the header .* does not name the x, y and z"):
        read_phyphox(export)
    _rewrite(export, "Gyroscope.csv", lambda t: t.replace('"Absolute (rad/s)"', '"X (rad/s)"', 1))
    _rewrite(export, "Gyroscope.csv", lambda t: t.replace('"Time (s)"', '"Time (ms)"', 1))
    with pytest.raises(PhyphoxFormatError, match=r"Gyroscope\.csv: column 1 .* unit 'ms'"):
        read_phyphox(export)


def test_two_tables_of_one_sensor_are_refused(export):
    shutil.copy(export / "Gyroscope.csv", export / "Raw Data.csv")
    with pytest.raises(PhyphoxFormatError, match=r"two tables of the gyroscope: .*Gyroscope\.csv and .*Raw Data\.csv"):
        read_phyphox(export)


def test_zip_member_names_with_a_leading_slash_or_backslashes(tmp_path, export):
    for name, sep, lead in (("lead.zip", "/", "/"), ("back.zip", "\\", "")):
        z = tmp_path / name
        with zipfile.ZipFile(z, "w") as zf:
            for folder in ("A", "B"):
                for p in sorted(export.rglob("*")):
                    if p.is_file():
                        zf.write(p, lead + folder + sep + p.relative_to(export).as_posix().replace("/", sep))
        found = find_exports(z)
        assert found == ["A/", "B/"], (name, found)
        rec = read_phyphox(z, export=found[0])
        assert rec.start_unix_s is not None, name        # its meta/ found too


def test_location_and_meta_values_that_mean_unknown(export):
    # a receiver with no fix writes 0, 0; an accuracy of -1 is "unknown", not a good fix
    def nulls(text):
        head, first, second, *rest = text.splitlines()
        f = first.split(",")
        f[1] = f[2] = "0.000000000E0"
        s2 = second.split(",")
        s2[6] = "-1.000000000E0"
        return "\n".join([head, ",".join(f), ",".join(s2), *rest])

    _rewrite(export, "Location.csv", nulls)
    with pytest.warns(PhyphoxWarning, match=r"Location\.csv: 1 fix\(es\) at latitude 0, longitude 0"):
        g = read_phyphox(export).gnss
    assert np.isnan(g.lat_deg[0]) and np.isnan(g.lon_deg[0]) and np.isnan(g.h_accuracy_m[1])
    assert np.isfinite(g.lat_deg[1:]).all()
    # a system time in milliseconds gives no absolute time (1.7e12 s had been taken)
    _rewrite(export, "meta/time.csv", lambda t: t.replace(",1767437012.314,", ",1767437012314.0,"))
    with pytest.warns(PhyphoxWarning, match=r"time\.csv: the start's system time .* is not a Unix time"):
        assert read_phyphox(export).start_unix_s is None
    # an experiment that starts again before it paused: the meta data are not believed
    _rewrite(export, "meta/time.csv", lambda t: t.rstrip("\n") + '\n"PAUSE",1.0E1,1767437022.314,"x"\n'
             '"START",5.0E0,1767437030.314,"y"\n')
    with pytest.warns(PhyphoxWarning, match=r"starts again at 5\.0 s, before its pause at 10\.0 s: its pauses"):
        rec = read_phyphox(export)
    assert rec.pauses == () and rec.device        # (the device's properties are kept)


def test_utf16_stuck_sensors_and_blank_lines_after_the_header(export):
    good = read_phyphox(export)
    _rewrite(export, "Accelerometer.csv", lambda t: t.replace("\n", "\n\n", 1))     # a blank line after the header
    np.testing.assert_array_equal(read_phyphox(export).accel_b, good.accel_b)
    # and the lines keep their numbers: the third data row, on line 5, named as such
    text = (export / "Accelerometer.csv").read_text(encoding="utf-8")
    lines = text.split("\n")
    lines[4] = lines[4].replace("E", "x", 1)
    (export / "Accelerometer.csv").write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(PhyphoxFormatError, match=r"Accelerometer\.csv: line 5, column"):
        read_phyphox(export)
    for enc in ("utf-16", "utf-16-le"):                  # with its byte-order mark and without
        (export / "Accelerometer.csv").write_bytes(text.encode(enc))
        with pytest.raises(PhyphoxFormatError, match=r"Accelerometer\.csv: UTF-16 text"):
            read_phyphox(export)
    (export / "Accelerometer.csv").write_text(text, encoding="utf-8")

    def stuck(t):
        head, *rows = t.splitlines()
        return "\n".join([head] + [r.split(",", 1)[0] + ",0.0E0,0.0E0,0.0E0" for r in rows if r.strip()])

    _rewrite(export, "Gyroscope.csv", stuck)
    with pytest.raises(PhyphoxFormatError, match=r"Gyroscope\.csv: every sample reads \[0\.0, 0\.0, 0\.0\]"):
        read_phyphox(export)


def test_headers_with_spaces_and_files_in_degrees_or_g(export):
    good = read_phyphox(export)
    # a tool's export: a space after each comma, degrees per second and g
    _rewrite(export, "Gyroscope.csv", lambda t: "\n".join(
        [t.splitlines()[0].replace("rad/s", "deg/s").replace(",", ", ")]
        + [",".join([r.split(",")[0]] + [f"{np.degrees(float(v)):.9E}" for v in r.split(",")[1:]])
           for r in t.splitlines()[1:] if r.strip()]))
    _rewrite(export, "Accelerometer.csv", lambda t: "\n".join(
        [t.splitlines()[0].replace("m/s^2", "g")]
        + [",".join([r.split(",")[0]] + [f"{float(v) / 9.80665:.12E}" for v in r.split(",")[1:]])
           for r in t.splitlines()[1:] if r.strip()]))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = read_phyphox(export)
    said = " ".join(str(w.message) for w in caught)
    assert "in deg/s, converted to rad/s" in said and "in g, converted to m/s^2" in said, said
    np.testing.assert_allclose(rec.gyro_b, good.gyro_b, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(rec.accel_b, good.accel_b, rtol=1e-8, atol=1e-10)


def test_a_path_given_as_bytes(export):
    import os

    assert read_phyphox(os.fsencode(export)).accel_b.shape == read_phyphox(export).accel_b.shape
    with pytest.raises(PhyphoxFormatError, match="an empty path"):
        read_phyphox(b"")            # (not the current folder)
    with pytest.raises(PhyphoxFormatError, match="an empty path"):
        find_exports(b"  ")


def test_a_write_and_read_without_a_start_time_says_nothing(tmp_path, rng):
    rec = make_recording(rng, duration_s=20.0)
    rec = Recording(rec.accel_time_s, rec.accel_b, rec.gyro_time_s, rec.gyro_b, rec.gnss, rec.device, None,
                    rec.pauses, rec.source)
    out = write_phyphox(rec, tmp_path / "e")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_phyphox(out).start_unix_s is None
