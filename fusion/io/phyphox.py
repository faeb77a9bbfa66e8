"""Read and write phyphox exports: a zip, its unpacked folder, or a single ``Raw Data.csv``.

phyphox writes one CSV per sensor in one of five dialects (separator and decimal mark),
with headers that differ between iOS and Android and between languages. Columns are
therefore identified by their position and unit, never by their exact name. Times are
seconds from the experiment start; absolute time exists only in ``meta/time.csv``.

Nothing here writes into the folder or zip it reads.
"""
from __future__ import annotations

import csv
import io
import lzma
import re
import stat
import warnings
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._format import DIALECTS, PhyphoxFormatError, PhyphoxWarning, _Dialect
from .phyphox_writer import write_phyphox
from .plausibility import check_sensor
from .recording import GnssTrack, Recording

__all__ = ["read_phyphox", "write_phyphox", "find_exports", "PhyphoxFormatError", "PhyphoxWarning",
           "DIALECTS", "MAX_FILE_BYTES"]


_ACCEL_NAMES = ("accelerometer.csv", "acceleration.csv", "acceleration with g.csv")
_GYRO_NAMES = ("gyroscope.csv",)
_LOC_NAMES = ("location.csv", "gps.csv")
_MISSING_TOKENS = {"", "nan", "-nan", "NaN".lower()}


# ----------------------------------------------------------------------------- sources
#: Largest sensor file read, bytes (uncompressed). An hour at 500 Hz is about 100 MB; parsing
#: takes up to about 20 times the file in memory.
MAX_FILE_BYTES = 256 << 20
#: Longest header line or field, characters.
MAX_HEADER_CHARS = 4096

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
        try:
            return raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            return raw.decode("latin-1")

    def close(self) -> None:
        if self._zip is not None:
            self._zip.close()


# ----------------------------------------------------------------------------- parsing
def _sniff(header: str, first_row: str | None, label: str) -> _Dialect:
    counts = {s: header.count(s) for s in (",", ";", "\t")}
    # Quoted names may contain commas in no known export; the most frequent separator wins.
    sep = max(counts, key=counts.get)
    if counts[sep] == 0:
        raise PhyphoxFormatError(f"{label}: line 1: no column separator found in the header {header!r}")
    decimal = "."
    if sep != "," and first_row is not None and "," in first_row:
        decimal = ","
    return _Dialect(sep, decimal)


@dataclass
class _Table:
    header: list[str]
    data: np.ndarray  # (n_rows, n_cols)
    label: str


def _parse_csv(text: str, label: str, *, missing_minus_one: tuple[int, ...] = (),
               lenient: bool = False) -> _Table:
    """Parse one sensor CSV. ``lenient`` (for ``Location.csv``, which locating never needs):
    a cell that is not a number becomes NaN and a row with the wrong number of cells is
    dropped, each counted in a :class:`PhyphoxWarning`, instead of refusing the file."""
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise PhyphoxFormatError(f"{label}: the file is empty")
    if len(lines[0]) > MAX_HEADER_CHARS:
        raise PhyphoxFormatError(f"{label}: line 1: the header is {len(lines[0])} characters long "
                                 f"(at most {MAX_HEADER_CHARS}): not a phyphox header")
    dialect = _sniff(lines[0], lines[1] if len(lines) > 1 else None, label)
    try:
        header = next(csv.reader([lines[0]], delimiter=dialect.sep))
    except csv.Error as exc:
        raise PhyphoxFormatError(f"{label}: line 1: the header cannot be parsed ({exc})") from None
    header = [h.strip() for h in header]
    ncol = len(header)
    if ncol < 2:
        raise PhyphoxFormatError(f"{label}: line 1: expected a time column and at least one value "
                                 f"column (got {ncol} column)")
    if len(lines) == 1:
        raise PhyphoxFormatError(f"{label}: the file has a header but no data rows")
    body = "\n".join(lines[1:])
    if dialect.decimal == ",":
        body = body.replace(",", ".")
    fast = _fast_parse(body, dialect.sep, ncol)
    if fast is not None:
        data = fast
        for j in missing_minus_one:
            if j < ncol:
                col = data[:, j]
                col[col == -1.0] = np.nan
        return _Table(header, data, label)
    rows = body.split("\n")
    data = np.empty((len(rows), ncol))
    keep = np.ones(len(rows), bool)
    bad_rows, bad_cells, first_bad = 0, 0, None
    for i, row in enumerate(rows):
        fields = row.split(dialect.sep)
        if len(fields) != ncol:
            what = "truncated" if i == len(rows) - 1 and len(fields) < ncol else "malformed"
            msg = (f"{label}: line {i + 2}: expected {ncol} columns as in the header, got {len(fields)} "
                   f"({what} row {row[:80]!r})")
            if not lenient:
                raise PhyphoxFormatError(msg)
            keep[i] = False
            bad_rows += 1
            first_bad = first_bad or msg
            continue
        for j, f in enumerate(fields):
            f = f.strip().strip('"')
            try:
                data[i, j] = float(f) if f.lower() not in _MISSING_TOKENS else np.nan
            except ValueError:
                msg = f"{label}: line {i + 2}, column {j + 1} ({header[j]!r}): {f[:40]!r} is not a number"
                if not lenient:
                    raise PhyphoxFormatError(msg) from None
                data[i, j] = np.nan
                bad_cells += 1
                first_bad = first_bad or msg
    if bad_rows or bad_cells:
        warnings.warn(PhyphoxWarning(f"{first_bad}; {bad_rows} malformed row(s) dropped and {bad_cells} "
                                     f"cell(s) read as missing in {label}"), stacklevel=4)
        data = data[keep]
        if data.shape[0] == 0:
            raise PhyphoxFormatError(f"{label}: no readable data rows")
    for j in missing_minus_one:
        if j < ncol:
            col = data[:, j]
            col[col == -1.0] = np.nan
    return _Table(header, data, label)


def _fast_parse(body: str, sep: str, ncol: int):
    """numpy's C parser for well-formed files; None sends the caller to the careful path,
    which finds and names the offending line."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            a = np.loadtxt(io.StringIO(body), delimiter=sep, dtype=float, ndmin=2, comments=None)
    except ValueError:
        return None
    if a.shape[1] != ncol:
        return None
    return a


def _check_time(table: _Table) -> np.ndarray:
    t = table.data[:, 0]
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise PhyphoxFormatError(f"{table.label}: line {i + 2}: the time is missing (NaN)")
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0])
        raise PhyphoxFormatError(
            f"{table.label}: line {i + 3}: time runs backwards or repeats "
            f"({float(t[i + 1])!r} s after {float(t[i])!r} s)")
    return t


def _unit_of(name: str) -> str:
    m = re.search(r"\(([^)]*)\)\s*$", name)
    return m.group(1).strip().lower() if m else ""


def _kind_of(table: _Table) -> str:
    """'accel', 'linear', 'gyro' or 'location', from the header's units and words."""
    units = [_unit_of(h) for h in table.header[1:]]
    words = " ".join(table.header).lower()
    if any(u in ("°", "deg", "degrees") for u in units) or "latitude" in words:
        return "location"
    if any(u in ("rad/s",) for u in units):
        return "gyro"
    if any(u in ("m/s^2", "m/s²", "m/s2") for u in units):
        return "linear" if "linear" in words else "accel"
    raise PhyphoxFormatError(
        f"{table.label}: cannot tell which sensor this is from its header {table.header}")


def _xyz(table: _Table, unit_options: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    if table.data.shape[1] < 4:
        raise PhyphoxFormatError(
            f"{table.label}: expected a time column and 3 axes, got {table.data.shape[1]} columns "
            f"{table.header}")
    for j in range(1, 4):
        u = _unit_of(table.header[j])
        if u and u not in unit_options:
            raise PhyphoxFormatError(
                f"{table.label}: column {j + 1} ({table.header[j]!r}) has unit {u!r}, expected one of "
                f"{list(unit_options)}")
    t = table.data[:, 0]
    d = np.diff(t)
    if np.any(d == 0) and not np.any(d < 0) and np.all(np.isfinite(t)):
        # Real exports repeat a time stamp now and then (two samples delivered in one batch).
        # Such samples are averaged into one; times that decrease remain an error.
        uniq, inv = np.unique(t, return_inverse=True)
        merged = np.zeros((uniq.size, table.data.shape[1]))
        np.add.at(merged, inv, table.data)
        merged /= np.bincount(inv)[:, None]
        table = _Table(table.header, merged, table.label)
    t = _check_time(table)
    xyz = table.data[:, 1:4]
    bad = ~np.all(np.isfinite(xyz), axis=1)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise PhyphoxFormatError(
            f"{table.label}: line {i + 2}: a sensor value is missing (NaN); "
            f"{int(bad.sum())} of {bad.size} rows have one")
    return t, xyz


def _gnss(table: _Table) -> GnssTrack:
    if table.data.shape[1] < 3:
        raise PhyphoxFormatError(
            f"{table.label}: expected at least time, latitude and longitude, got {table.header}")
    data = table.data
    t = data[:, 0]
    good = np.isfinite(t)
    if not good.all():
        warnings.warn(PhyphoxWarning(f"{table.label}: {int((~good).sum())} fix(es) without a time dropped "
                                     f"(first at line {int(np.flatnonzero(~good)[0]) + 2})"), stacklevel=4)
        data = data[good]
    t = data[:, 0]
    # fixes must move forward in time; a fix that goes back is dropped, not the track
    back = np.zeros(t.size, bool)
    last = -np.inf
    for i in range(t.size):
        if t[i] < last:
            back[i] = True
        else:
            last = t[i]
    if back.any():
        warnings.warn(PhyphoxWarning(f"{table.label}: {int(back.sum())} fix(es) whose time runs backwards "
                                     f"dropped (first at line {int(np.flatnonzero(back)[0]) + 2})"), stacklevel=4)
        data = data[~back]
        t = data[:, 0]
    if t.size and np.any(np.diff(t) == 0):
        # Phones deliver bursts of fixes with one time stamp (seen in real iOS exports).
        # Keep, per time, the fix with the best reported horizontal accuracy.
        acc = data[:, 6] if data.shape[1] > 6 else np.zeros(t.size)
        acc = np.where(np.isfinite(acc), acc, np.inf)
        order = np.lexsort((acc, t))
        first = np.concatenate([[True], np.diff(t[order]) > 0])
        data = data[order[first]]
        t = data[:, 0]
    if t.size == 0:
        raise PhyphoxFormatError(f"{table.label}: no fix with a time")
    cols = [data[:, j].copy() if j < data.shape[1] else np.full(t.shape, np.nan) for j in range(1, 8)]
    lat, lon = cols[0], cols[1]
    off = ~((np.abs(lat) <= 90) & (np.abs(lon) <= 180))
    off &= np.isfinite(lat) | np.isfinite(lon)
    if off.any():
        warnings.warn(PhyphoxWarning(f"{table.label}: {int(off.sum())} fix(es) with a latitude or longitude out "
                                     f"of range read as missing"), stacklevel=4)
        lat[off] = np.nan
        lon[off] = np.nan
    for c in cols[2:]:
        c[~np.isfinite(c) | (np.abs(c) > 1e7)] = np.nan
    return GnssTrack(t, *cols, source=table.label)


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
    names = {n.lower(): n for n in src.names()}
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
                if start_unix is None:
                    start_unix = t_sys - t_exp
                if paused_at is not None:
                    pauses.append((paused_at, t_exp))
                    paused_at = None
            elif event == "PAUSE":
                paused_at = t_exp
    return device, start_unix, tuple(pauses)


def _rows(text: str, label: str) -> list[list[str]]:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        return []
    sep = max((",", ";", "\t"), key=lines[0].count)
    try:
        return [r for r in csv.reader(lines, delimiter=sep)]
    except csv.Error as exc:
        raise PhyphoxFormatError(f"{label}: cannot be parsed as CSV ({exc})") from None


def _find(names: list[str], wanted: tuple[str, ...], where: str = "", what: str = "") -> str | None:
    """The one file of ``names`` (one export's) named as one of ``wanted``; more than one
    is an error: an export holds one table per sensor, and two would be two recordings'."""
    found = [n for n in names if n.rsplit("/", 1)[-1].lower() in wanted]
    if len(found) > 1:
        raise PhyphoxFormatError(
            f"{where}: {len(found)} files could each be the {what or 'same sensor'} "
            f"({', '.join(sorted(n.rsplit('/', 1)[-1] for n in found))}); one export has one per sensor: "
            "are two recordings mixed in this folder?")
    return found[0] if found else None


def _folder_of(name: str) -> str:
    return name[: len(name) - len(name.rsplit("/", 1)[-1])]


def _sensor_csvs(names: list[str]) -> list[str]:
    """Sensor CSVs: not in a ``meta/`` folder, not macOS resource forks (``__MACOSX/``, ``._x``)."""
    out = []
    for n in names:
        low = "/" + n.lower()
        base = n.rsplit("/", 1)[-1]
        if low.endswith(".csv") and "/meta/" not in low and "/__macosx/" not in low and not base.startswith("._"):
            out.append(n)
    return out


_IMU_NAMES = _ACCEL_NAMES + _GYRO_NAMES + ("raw data.csv",)


def _exports_in(csvs: list[str]) -> dict[str, list[str]]:
    """Folders (relative, '' for the root) holding an IMU sensor file, with those files."""
    out: dict[str, list[str]] = {}
    for n in csvs:
        if n.rsplit("/", 1)[-1].lower() in _IMU_NAMES:
            out.setdefault(_folder_of(n), []).append(n.rsplit("/", 1)[-1])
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
    if path is None or (isinstance(path, (str, bytes)) and not str(path).strip()):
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
        jumps, no units of g or deg/s, no impossible magnitudes; a few impossible samples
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
        clock jump, or values no phone sensor gives (units of g or deg/s, impossible
        magnitudes); an accelerometer and a gyroscope that start or stop more than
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
        prefix = export.replace("\\", "/").strip("/")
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
    gyr_name = _find(here, _GYRO_NAMES, where, "gyroscope")
    raw_name = _find(here, ("raw data.csv",), where, "raw data")
    tables: dict[str, _Table] = {}
    # the accelerometer's names (with gravity) may also hold a linear acceleration: two
    # tables are refused only when both are the accelerometer's
    acc_tabs = [_parse_csv(src.read_text(n), src.label(n)) for n in here
                if n.rsplit("/", 1)[-1].lower() in _ACCEL_NAMES]
    with_g = [t for t in acc_tabs if _kind_of(t) == "accel"]
    if len(with_g) > 1:
        raise PhyphoxFormatError(
            f"{where}: {len(with_g)} files could each be the accelerometer "
            f"({', '.join(sorted(t.label.rsplit('/', 1)[-1] for t in with_g))}); one export has one per "
            "sensor: are two recordings mixed in this folder?")
    for tab in with_g + [t for t in acc_tabs if _kind_of(t) != "accel"]:
        tables.setdefault(_kind_of(tab), tab)
    for name in (gyr_name, raw_name):
        if name is not None:
            tab = _parse_csv(src.read_text(name), src.label(name))
            tables.setdefault(_kind_of(tab), tab)
    missing = [s for s, k in (("accelerometer", "accel"), ("gyroscope", "gyro"))
               if k not in tables]
    if missing:
        raise PhyphoxFormatError(
            f"{where}: missing sensor file(s) for {', '.join(missing)} "
            f"(looked for {', '.join(n.title() for n in _ACCEL_NAMES[:1] + _GYRO_NAMES)}; "
            f"found {', '.join(sorted(n.rsplit('/', 1)[-1] for n in here)) or 'no sensor file'})")
    locs = [n for n in here if n.rsplit("/", 1)[-1].lower() in _LOC_NAMES]
    if len(locs) > 1:
        # locating never needs GNSS: read without it rather than guess which is this recording's
        warnings.warn(f"{where}: {len(locs)} location files ({', '.join(sorted(n.rsplit('/', 1)[-1] for n in locs))}); "
                      "which is this recording's is not known: the recording is read without GNSS",
                      PhyphoxWarning, stacklevel=3)
        gnss = None
    else:
        gnss = _read_gnss(src, locs[0]) if locs else None
    device, start_unix, pauses = _read_meta(src, prefix)
    ta, acc = _xyz(tables["accel"], ("m/s^2", "m/s²", "m/s2"))
    tg, gyr = _xyz(tables["gyro"], ("rad/s",))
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
    units = ("rad/s",) if kind == "gyro" else ("m/s^2", "m/s²", "m/s2")
    t, xyz = _xyz(tab, units)
    return kind, t, xyz
