"""Read and write phyphox exports: a zip, its unpacked folder, or a single ``Raw Data.csv``.

phyphox writes one CSV per sensor in one of five dialects (separator and decimal mark),
with headers that differ between iOS and Android and between languages. Columns are
therefore identified by their position and unit, never by their exact name. Times are
seconds from the experiment start; absolute time exists only in ``meta/time.csv``.

Nothing here writes into the folder or zip it reads.
"""
from __future__ import annotations

import lzma
import stat
import warnings
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ._format import DIALECTS, PhyphoxFormatError, PhyphoxWarning, _Dialect
from .phyphox_tables import ACCEL_UNITS, GYRO_UNITS, _gnss, _kind_of, _parse_csv, _rows, _Table, _xyz
from .phyphox_writer import write_phyphox
from .plausibility import check_sensor
from .recording import GnssTrack, Recording

__all__ = ["read_phyphox", "write_phyphox", "find_exports", "PhyphoxFormatError", "PhyphoxWarning",
           "DIALECTS", "MAX_FILE_BYTES"]


_ACCEL_NAMES = ("accelerometer.csv", "acceleration.csv", "acceleration with g.csv")
_GYRO_NAMES = ("gyroscope.csv",)
_LOC_NAMES = ("location.csv", "gps.csv")


# ----------------------------------------------------------------------------- sources
#: Largest sensor file read, bytes (uncompressed). An hour at 500 Hz is about 100 MB; parsing
#: takes up to about 20 times the file in memory.
MAX_FILE_BYTES = 256 << 20

#: What the zip module and its decompressors raise on a damaged archive.
_ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, lzma.LZMAError, EOFError, NotImplementedError, RuntimeError,
               ValueError, OSError)


def _zip_problem(exc: BaseException) -> str:
    msg = str(exc) or type(exc).__name__
    if isinstance(exc, RuntimeError) and "encrypt" in msg.lower():
        return "the member is encrypted"
    if isinstance(exc, NotImplementedError):
        return f"unsupported compression ({msg})"
    return f"damaged ({type(exc).__name__}: {msg})"


def _is_regular(path: Path) -> bool:
    try:
        return stat.S_ISREG(path.stat().st_mode)
    except OSError:
        return False


class _Source:
    """A uniform view of a folder or a zip: list relative file names, read text."""

    def __init__(self, path: Path, max_bytes: int = MAX_FILE_BYTES):
        self.path = path
        self.max_bytes = int(max_bytes)
        if path.is_dir():
            self._zip = None
            self._names = [str(p.relative_to(path)).replace("\\", "/")
                           for p in sorted(path.rglob("*")) if _is_regular(p)]
        elif _is_regular(path):
            try:
                with open(path, "rb") as fh:
                    magic = fh.read(4)
            except OSError as exc:
                raise PhyphoxFormatError(f"{path}: cannot be read ({exc.strerror or exc})") from None
            try:
                self._zip = zipfile.ZipFile(path)
            except _ZIP_ERRORS as exc:
                if magic == b"PK\x03\x04":
                    raise PhyphoxFormatError(f"{path}: a truncated or damaged zip ({_zip_problem(exc)})") from None
                raise PhyphoxFormatError(f"{path}: not a folder, a zip or a CSV file") from None
            self._names = [i.filename for i in self._zip.infolist() if not i.is_dir()]
        else:
            raise PhyphoxFormatError(f"{path}: not a regular file or folder (a pipe, a device or a socket)")

    def names(self) -> list[str]:
        return list(self._names)

    def label(self, name: str) -> str:
        return f"{self.path}/{name}" if self._zip is None else f"{self.path}!{name}"

    def read_text(self, name: str) -> str:
        label = self.label(name)
        too_big = (f"{label}: larger than the limit of {self.max_bytes} bytes "
                   f"(fusion.io.phyphox.MAX_FILE_BYTES; read_phyphox(max_file_bytes=...))")
        if self._zip is None:
            raw = _read_bytes(self.path / name, self.max_bytes)
        else:
            try:
                info = self._zip.getinfo(name)
                if info.file_size > self.max_bytes:
                    raise PhyphoxFormatError(too_big)
                with self._zip.open(info) as fh:   # the declared size may lie: read at most the limit
                    raw = fh.read(self.max_bytes + 1)
            except PhyphoxFormatError:
                raise
            except _ZIP_ERRORS as exc:
                raise PhyphoxFormatError(f"{label}: cannot be read from the zip: {_zip_problem(exc)}") from None
            if len(raw) > self.max_bytes:
                raise PhyphoxFormatError(too_big)
        if raw[:2] in (b"\xff\xfe", b"\xfe\xff") or raw[:200].count(b"\x00") > 20:
            raise PhyphoxFormatError(f"{label}: UTF-16 text (or binary); phyphox writes UTF-8: save it as UTF-8")
        try:
            return raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            return raw.decode("latin-1")

    def close(self) -> None:
        if self._zip is not None:
            self._zip.close()


def _read_gnss(src: "_Source", name: str) -> GnssTrack | None:
    """The GNSS track, or None with a warning: locating never needs it."""
    label = src.label(name)
    try:
        g = _gnss(_parse_csv(src.read_text(name), label, missing_minus_one=(4, 5), lenient=True))
    except PhyphoxFormatError as exc:
        warnings.warn(PhyphoxWarning(f"{exc}; the recording is read without GNSS"), stacklevel=3)
        return None
    if not np.any(g.valid()):
        warnings.warn(PhyphoxWarning(f"{label}: no fix has a position; the recording is read without GNSS"),
                      stacklevel=3)
        return None
    return g


def _read_meta(src: _Source, prefix: str) -> tuple[dict, float | None, tuple]:
    """Device properties, the start's Unix time and the pauses; a broken meta file is
    warned about and ignored (the sensors do not depend on it)."""
    try:
        return _read_meta_strict(src, prefix)
    except PhyphoxFormatError as exc:
        warnings.warn(PhyphoxWarning(f"{exc}; the export's meta data are ignored"), stacklevel=3)
        return {}, None, ()


def _read_meta_strict(src: _Source, prefix: str) -> tuple[dict, float | None, tuple]:
    device: dict = {}
    start_unix = None
    pauses = []
    backwards = None
    names = {_posix(n).lower(): n for n in src.names()}
    dev = names.get((prefix + "meta/device.csv").lower())
    if dev is not None:
        for row in _rows(src.read_text(dev), src.label(dev))[1:]:
            if len(row) >= 2:
                device[row[0]] = row[1]
    tim = names.get((prefix + "meta/time.csv").lower())
    if tim is not None:
        label = src.label(tim)
        paused_at = None
        for k, row in enumerate(_rows(src.read_text(tim), label)[1:], start=2):
            if len(row) < 3:
                raise PhyphoxFormatError(f"{label}: line {k}: expected event, experiment time and "
                                         f"system time, got {row}")
            event = row[0].strip().upper()
            try:
                t_exp = float(row[1].replace(",", "."))
                t_sys = float(row[2].replace(",", "."))
                if not (np.isfinite(t_exp) and np.isfinite(t_sys)):
                    raise ValueError
            except ValueError:
                raise PhyphoxFormatError(f"{label}: line {k}: times {row[1:3]} are not numbers") from None
            if event == "START":
                if start_unix is None and t_sys != 0.0:      # (0: not known, as write_phyphox writes it)
                    start_unix = t_sys - t_exp
                if paused_at is not None:
                    if t_exp < paused_at and backwards is None:
                        backwards = (f"{label}: line {k}: the experiment starts again at {t_exp!r} s, before "
                                     f"its pause at {paused_at!r} s: its pauses are not believed")
                    pauses.append((paused_at, t_exp))
                    paused_at = None
            elif event == "PAUSE":
                paused_at = t_exp
    if backwards is not None:
        warnings.warn(PhyphoxWarning(backwards), stacklevel=4)
        pauses = []
    if start_unix is not None and not UNIX_S_RANGE[0] <= start_unix <= UNIX_S_RANGE[1]:
        warnings.warn(PhyphoxWarning(f"{src.label(tim)}: the start's system time {start_unix!r} is not a Unix "
                                     "time in seconds (in milliseconds?): the absolute time is not known"),
                      stacklevel=4)
        start_unix = None
    return device, start_unix, tuple(pauses)


#: a start's Unix time, s, is believed in this range (2001-09-09 to 2286-11-20)
UNIX_S_RANGE = (1e9, 1e10)


def _named(names: list[str], wanted: tuple[str, ...]) -> list[str]:
    """The files of ``names`` (one export's) whose name is one of ``wanted``."""
    return [n for n in names if _base_of(n).lower() in wanted]


def _at_most_one(found: list[str], where: str, what: str) -> str | None:
    """The one of ``found`` (files or their labels), or None; more than one is an error: an
    export holds one table per sensor, and two would be two recordings'."""
    if len(found) > 1:
        raise PhyphoxFormatError(
            f"{where}: {len(found)} files could each be the {what} "
            f"({', '.join(sorted(n.rsplit('/', 1)[-1] for n in found))}); one export has one per sensor: "
            "are two recordings mixed in this folder?")
    return found[0] if found else None


def _posix(name: str) -> str:
    """A member's name relative and with ``/`` between folders (zips may write ``\\``, or start
    their names with ``/``)."""
    return name.replace("\\", "/").lstrip("/")


def _base_of(name: str) -> str:
    """A member's file name."""
    return _posix(name).rsplit("/", 1)[-1]


def _folder_of(name: str) -> str:
    """A member's folder, with one trailing ``/`` ('' for the root)."""
    folder = _posix(name).rpartition("/")[0].rstrip("/")
    return folder + "/" if folder else ""


def _sensor_csvs(names: list[str]) -> list[str]:
    """Sensor CSVs: not in a ``meta/`` folder, not macOS resource forks (``__MACOSX/``, ``._x``)."""
    out = []
    for n in names:
        low = "/" + _posix(n).lower()
        base = _base_of(n)
        if low.endswith(".csv") and "/meta/" not in low and "/__macosx/" not in low and not base.startswith("._"):
            out.append(n)
    return out


_IMU_NAMES = _ACCEL_NAMES + _GYRO_NAMES + ("raw data.csv",)


def _exports_in(csvs: list[str]) -> dict[str, list[str]]:
    """Folders (relative, '' for the root) holding an IMU sensor file, with those files."""
    out: dict[str, list[str]] = {}
    for n in csvs:
        if _base_of(n).lower() in _IMU_NAMES:
            out.setdefault(_folder_of(n), []).append(_base_of(n))
    return out


def find_exports(path) -> list[str]:
    """The phyphox exports inside a folder or zip: the sub-folders (relative, with a trailing
    ``/``; ``''`` for the root itself) that hold an accelerometer or gyroscope file. Pass one
    of them as ``read_phyphox(path, export=...)``."""
    path = _checked_path(path)
    if path.is_file() and path.suffix.lower() == ".csv":
        return [""]
    src = _Source(path)
    try:
        return sorted(_exports_in(_sensor_csvs(src.names())))
    finally:
        src.close()


def _checked_path(path) -> Path:
    if isinstance(path, bytes):
        import os

        path = os.fsdecode(path)
    if path is None or (isinstance(path, str) and not path.strip()):
        raise PhyphoxFormatError("an empty path: name a phyphox export (a zip or its folder)")
    path = Path(path)
    try:
        exists = path.exists()
    except OSError as exc:   # a name too long, a loop of links
        raise PhyphoxFormatError(f"{str(path)[:200]}: not a usable path ({exc.strerror or exc})") from None
    if not exists:
        raise FileNotFoundError(f"{path}: no such file or folder")
    return path


def read_phyphox(path, *, export: str | None = None, max_file_bytes: int = MAX_FILE_BYTES,
                 max_gap_s: float = 5.0, check_plausible: bool = True) -> Recording:
    """Read a phyphox export into a :class:`Recording`.

    Parameters
    ----------
    path : str or Path
        A phyphox export zip, the folder it unpacks to, or one ``Raw Data.csv`` (or any
        single sensor CSV). A zip may hold the export at its root or in one sub-folder.
    export : str, optional
        Which export to read when ``path`` holds several (a sub-folder from
        :func:`find_exports`). Without it such a path is refused: exports are never mixed.
    max_file_bytes : int
        Largest sensor file read (uncompressed), bytes.
    max_gap_s : float
        Longest stretch without accelerometer or gyroscope samples, outside the pauses of
        ``meta/time.csv``, that is accepted; a longer jump of the clock is refused rather
        than interpolated across.
    check_plausible : bool
        Check the clock and the values against what a phone in a vehicle records (no clock
        jumps, no values in g or deg/s under m/s² and rad/s headers, no impossible
        magnitudes, no sensor that reads one value throughout; a few impossible samples
        are replaced by their neighbours' values with a warning; the two sensors start and
        stop together). Off, the files are read as they are (for tools that handle any
        sensor data).

    Returns
    -------
    Recording
        All its files come from one folder: the accelerometer, gyroscope, location and
        meta files of that export. A broken ``Location.csv`` gives a recording without GNSS
        and a :class:`PhyphoxWarning` naming the file and line.

    Raises
    ------
    FileNotFoundError
        The path does not exist.
    PhyphoxFormatError
        For everything else: an empty path, a special file, a damaged or encrypted zip, a
        file over the size limit, several exports in one path, a sensor file that is missing,
        malformed, empty, has text where a number belongs, times running backwards or a
        clock jump, times rounded so that many rows repeat, a header whose names contradict
        its columns, or values no phone sensor gives (values in g or deg/s under m/s² and rad/s
        headers, impossible magnitudes; headers that say g or deg/s are converted, with a
        warning); an accelerometer and a gyroscope that start or stop more than
        ``SENSOR_SPAN_TOL_S`` apart (with ``check_plausible``), or two tables in one export
        that are each this sensor's: the signs of two recordings mixed. The message names
        the file, the line and the problem.
    """
    path = _checked_path(path)
    if path.is_file() and not path.suffix.lower() == ".zip" and _is_regular(path) and \
            not zipfile.is_zipfile(path):
        return _read_single_csv(path)
    src = _Source(path, max_file_bytes)
    try:
        return _read_export(src, path, export, max_gap_s, check_plausible)
    finally:
        src.close()


def _read_export(src: _Source, path: Path, export: str | None, max_gap_s: float,
                 check_plausible: bool) -> Recording:
    names = src.names()
    csvs = _sensor_csvs(names)
    if not csvs:
        raise PhyphoxFormatError(f"{path}: holds no phyphox export (no sensor CSV files found)")
    exports = _exports_in(csvs)
    if export is not None:
        prefix = _posix(export).rstrip("/")
        prefix = prefix + "/" if prefix else ""
        if prefix not in exports:
            raise PhyphoxFormatError(f"{path}: no export {export!r} in it (exports: "
                                     f"{', '.join(repr(k) for k in sorted(exports)) or 'none'})")
    elif len(exports) > 1:
        listed = "; ".join(f"{k or './'} ({', '.join(sorted(v))})" for k, v in sorted(exports.items()))
        raise PhyphoxFormatError(
            f"{path}: holds sensor files in {len(exports)} folders, so more than one recording: {listed}. "
            f"Read one export at a time (read_phyphox(path, export=...), or pass its folder); "
            f"recordings are never combined")
    elif exports:
        prefix = next(iter(exports))
    else:
        prefix = _folder_of(csvs[0])
    here = [n for n in csvs if _folder_of(n) == prefix]
    where = f"{path}" + (f" (export {prefix})" if prefix else "")
    gyr_name = _at_most_one(_named(here, _GYRO_NAMES), where, "gyroscope")
    raw_name = _at_most_one(_named(here, ("raw data.csv",)), where, "raw data")
    tables: dict[str, _Table] = {}
    # the accelerometer's names (with gravity) may also hold a linear acceleration: two
    # tables are refused only when both are the accelerometer's
    acc_tabs = [_parse_csv(src.read_text(n), src.label(n)) for n in _named(here, _ACCEL_NAMES)]
    with_g = [t for t in acc_tabs if _kind_of(t) == "accel"]
    _at_most_one([t.label for t in with_g], where, "accelerometer")
    for tab in with_g + [t for t in acc_tabs if _kind_of(t) != "accel"]:
        tables.setdefault(_kind_of(tab), tab)
    for name in (gyr_name, raw_name):
        if name is not None:
            tab = _parse_csv(src.read_text(name), src.label(name))
            kind = _kind_of(tab)
            if kind in ("accel", "gyro") and kind in tables:
                # (two tables of one sensor: which is this recording's is not known)
                raise PhyphoxFormatError(f"{where}: two tables of the {_SENSOR_WORD[kind]}: "
                                         f"{tables[kind].label} and {tab.label}; one export holds one")
            tables.setdefault(kind, tab)
    missing = [s for s, k in (("accelerometer", "accel"), ("gyroscope", "gyro"))
               if k not in tables]
    if missing:
        raise PhyphoxFormatError(
            f"{where}: missing sensor file(s) for {', '.join(missing)} "
            f"(looked for {', '.join(n.title() for n in _ACCEL_NAMES[:1] + _GYRO_NAMES)}; "
            f"found {', '.join(sorted(n.rsplit('/', 1)[-1] for n in here)) or 'no sensor file'})")
    locs = _named(here, _LOC_NAMES)
    if len(locs) > 1:
        # locating never needs GNSS: read without it rather than guess which is this recording's
        warnings.warn(f"{where}: {len(locs)} location files ({', '.join(sorted(n.rsplit('/', 1)[-1] for n in locs))}); "
                      "which is this recording's is not known: the recording is read without GNSS",
                      PhyphoxWarning, stacklevel=3)
        gnss = None
    else:
        gnss = _read_gnss(src, locs[0]) if locs else None
    device, start_unix, pauses = _read_meta(src, prefix)
    ta, acc = _xyz(tables["accel"], ACCEL_UNITS)
    tg, gyr = _xyz(tables["gyro"], GYRO_UNITS)
    for label, t in ((tables["accel"].label, ta), (tables["gyro"].label, tg)):
        if t.size < 2:
            raise PhyphoxFormatError(f"{label}: {t.size} sample(s); a recording needs at least 2 per sensor")
    if check_plausible:
        acc = check_sensor(ta, acc, tables["accel"].label, "accel", pauses, max_gap_s)
        gyr = check_sensor(tg, gyr, tables["gyro"].label, "gyro", pauses, max_gap_s)
    overlap = min(ta[-1], tg[-1]) - max(ta[0], tg[0])
    span = max(ta[-1] - ta[0], tg[-1] - tg[0])
    both = (f"the accelerometer ({tables['accel'].label}: {ta[0]:.3f}-{ta[-1]:.3f} s) and the gyroscope "
            f"({tables['gyro'].label}: {tg[0]:.3f}-{tg[-1]:.3f} s)")
    if overlap < 0.5 * span:
        raise PhyphoxFormatError(f"{where}: {both} overlap for {max(overlap, 0.0):.3f} s of {span:.3f} s: "
                                 "not one recording")
    # one experiment's sensors start and stop together: within 0.16 s at the start and 0.01 s
    # at the end on the five real iPhone exports of data/phyphox-car-gyor. Two sensor files of
    # different recordings copied into one folder would otherwise be cut to their common span
    # and located as one drive
    tol = max(SENSOR_SPAN_TOL_S, SENSOR_SPAN_TOL_REL * span)
    d0, d1 = abs(tg[0] - ta[0]), abs(tg[-1] - ta[-1])
    if check_plausible and max(d0, d1) > tol:
        raise PhyphoxFormatError(
            f"{where}: {both} start {d0:.2f} s and stop {d1:.2f} s apart (one recording's sensors start "
            f"and stop together, within {tol:.2f} s): are they from two recordings? "
            f"(read_phyphox(..., check_plausible=False) reads them as they are)")
    if check_plausible and gnss is not None and gnss.time_s.size:
        # fixes on another clock than the IMU's (another recording's Location.csv, or a clock
        # shifted by an edit) would label every window from the wrong place
        lo, hi = max(ta[0], tg[0]), min(ta[-1], tg[-1])
        if gnss.time_s[-1] < lo or gnss.time_s[0] > hi:
            warnings.warn(f"{gnss.source or where}: the fixes ({gnss.time_s[0]:.1f}-{gnss.time_s[-1]:.1f} s) lie "
                          f"wholly outside the IMU's {lo:.1f}-{hi:.1f} s: not this recording's clock; the "
                          "recording is read without GNSS", PhyphoxWarning, stacklevel=3)
            gnss = None
    return Recording(ta, acc, tg, gyr, gnss, device, start_unix, pauses, str(path) + (f"!{prefix}" if export else ""))


_SENSOR_WORD = {"accel": "accelerometer", "gyro": "gyroscope"}

#: the most that an export's accelerometer and gyroscope may start or stop apart: this many
#: seconds, or this share of the recording if that is more
SENSOR_SPAN_TOL_S = 5.0
SENSOR_SPAN_TOL_REL = 0.02


def _read_bytes(path: Path, limit: int = None) -> bytes:
    limit = MAX_FILE_BYTES if limit is None else limit
    try:
        with open(path, "rb") as fh:
            raw = fh.read(limit + 1)
    except OSError as exc:
        raise PhyphoxFormatError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if len(raw) > limit:
        raise PhyphoxFormatError(f"{path}: larger than the limit of {limit} bytes "
                                 f"(fusion.io.phyphox.MAX_FILE_BYTES; read_phyphox(max_file_bytes=...))")
    return raw


def _read_single_csv(path: Path) -> Recording:
    raw = _read_bytes(path)
    if raw[:4] == b"PK\x03\x04":
        raise PhyphoxFormatError(f"{path}: a truncated or damaged zip (it starts like one but has no "
                                 f"readable directory)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    tab = _parse_csv(text, str(path))
    kind = _kind_of(tab)
    raise PhyphoxFormatError(
        f"{path}: a single {kind} CSV holds only one sensor; a Recording needs the accelerometer "
        f"and the gyroscope. Record both (phyphox 'Acceleration with g' + 'Gyroscope' in one "
        f"experiment) or read this file with read_phyphox_sensor()")


def read_phyphox_sensor(path) -> tuple[str, np.ndarray, np.ndarray]:
    """Read one sensor CSV (e.g. a ``Raw Data.csv``): ``(kind, time_s, values)``.

    ``kind`` is ``'accel'``, ``'linear'``, ``'gyro'`` or ``'location'``; ``values`` holds the
    columns after time (for the IMU kinds, the three axes).
    """
    path = _checked_path(path)
    if not _is_regular(path):
        raise PhyphoxFormatError(f"{path}: not a regular file")
    raw = _read_bytes(path)
    tab = _parse_csv(raw.decode("utf-8-sig", errors="replace"), str(path),
                     missing_minus_one=())
    kind = _kind_of(tab)
    if kind == "location":
        g = _gnss(_parse_csv(raw.decode("utf-8-sig", errors="replace"), str(path),
                             missing_minus_one=(4, 5)))
        return kind, g.time_s, np.column_stack([g.lat_deg, g.lon_deg, g.height_m, g.speed_mps,
                                                 g.heading_deg, g.h_accuracy_m, g.v_accuracy_m])
    t, xyz = _xyz(tab, GYRO_UNITS if kind == "gyro" else ACCEL_UNITS)
    return kind, t, xyz
