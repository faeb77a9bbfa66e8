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
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from .recording import GnssTrack, Recording

__all__ = ["read_phyphox", "write_phyphox", "PhyphoxFormatError", "DIALECTS"]


class PhyphoxFormatError(ValueError):
    """A phyphox export that cannot be read; the message names the file and the problem."""


@dataclass(frozen=True)
class _Dialect:
    sep: str
    decimal: str


#: The five CSV dialects phyphox offers, by the names ``write_phyphox`` takes.
DIALECTS: dict[str, _Dialect] = {
    "comma": _Dialect(",", "."),
    "tab": _Dialect("\t", "."),
    "semicolon": _Dialect(";", "."),
    "tab-decimal-comma": _Dialect("\t", ","),
    "semicolon-decimal-comma": _Dialect(";", ","),
}

_ACCEL_NAMES = ("accelerometer.csv", "acceleration.csv", "acceleration with g.csv")
_GYRO_NAMES = ("gyroscope.csv",)
_LOC_NAMES = ("location.csv", "gps.csv")
_MISSING_TOKENS = {"", "nan", "-nan", "NaN".lower()}


# ----------------------------------------------------------------------------- sources
class _Source:
    """A uniform view of a folder or a zip: list relative file names, read text."""

    def __init__(self, path: Path):
        self.path = path
        if path.is_dir():
            self._zip = None
            self._names = [str(p.relative_to(path)).replace("\\", "/")
                           for p in sorted(path.rglob("*")) if p.is_file()]
        elif zipfile.is_zipfile(path):
            self._zip = zipfile.ZipFile(path)
            self._names = [n for n in self._zip.namelist() if not n.endswith("/")]
        else:
            raise PhyphoxFormatError(f"{path}: not a folder, a zip or a CSV file")

    def names(self) -> list[str]:
        return list(self._names)

    def label(self, name: str) -> str:
        return f"{self.path}/{name}" if self._zip is None else f"{self.path}!{name}"

    def read_text(self, name: str) -> str:
        if self._zip is None:
            raw = (self.path / name).read_bytes()
        else:
            raw = self._zip.read(name)
        try:
            return raw.decode("utf-8-sig")
        except UnicodeDecodeError:
            return raw.decode("latin-1")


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


def _parse_csv(text: str, label: str, *, missing_minus_one: tuple[int, ...] = ()) -> _Table:
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise PhyphoxFormatError(f"{label}: the file is empty")
    dialect = _sniff(lines[0], lines[1] if len(lines) > 1 else None, label)
    header = next(csv.reader([lines[0]], delimiter=dialect.sep))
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
    for i, row in enumerate(rows):
        fields = row.split(dialect.sep)
        if len(fields) != ncol:
            what = "truncated" if i == len(rows) - 1 and len(fields) < ncol else "malformed"
            raise PhyphoxFormatError(
                f"{label}: line {i + 2}: expected {ncol} columns as in the header, got {len(fields)} "
                f"({what} row {row!r})")
        for j, f in enumerate(fields):
            f = f.strip().strip('"')
            try:
                data[i, j] = float(f) if f.lower() not in _MISSING_TOKENS else np.nan
            except ValueError:
                raise PhyphoxFormatError(
                    f"{label}: line {i + 2}, column {j + 1} ({header[j]!r}): {f!r} is not a number"
                ) from None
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
            f"({t[i + 1]!r} s after {t[i]!r} s)")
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
    t = table.data[:, 0]
    d = np.diff(t)
    if np.any(d == 0) and not np.any(d < 0):
        # Phones deliver bursts of fixes with one time stamp (seen in real iOS exports).
        # Keep, per time, the fix with the best reported horizontal accuracy.
        acc = table.data[:, 6] if table.data.shape[1] > 6 else np.zeros(t.size)
        acc = np.where(np.isfinite(acc), acc, np.inf)
        order = np.lexsort((acc, t))
        first = np.concatenate([[True], np.diff(t[order]) > 0])
        table = _Table(table.header, table.data[order[first]], table.label)
    t = _check_time(table)
    cols = [table.data[:, j] if j < table.data.shape[1] else np.full(t.shape, np.nan)
            for j in range(1, 8)]
    return GnssTrack(t, *cols, source=table.label)


def _read_meta(src: _Source, prefix: str) -> tuple[dict, float | None, tuple]:
    device: dict = {}
    start_unix = None
    pauses = []
    names = {n.lower(): n for n in src.names()}
    dev = names.get((prefix + "meta/device.csv").lower())
    if dev is not None:
        for row in _rows(src.read_text(dev))[1:]:
            if len(row) >= 2:
                device[row[0]] = row[1]
    tim = names.get((prefix + "meta/time.csv").lower())
    if tim is not None:
        label = src.label(tim)
        paused_at = None
        for k, row in enumerate(_rows(src.read_text(tim))[1:], start=2):
            if len(row) < 3:
                raise PhyphoxFormatError(f"{label}: line {k}: expected event, experiment time and "
                                         f"system time, got {row}")
            event = row[0].strip().upper()
            try:
                t_exp = float(row[1].replace(",", "."))
                t_sys = float(row[2].replace(",", "."))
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


def _rows(text: str) -> list[list[str]]:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        return []
    sep = max((",", ";", "\t"), key=lines[0].count)
    return [r for r in csv.reader(lines, delimiter=sep)]


def _find(names: list[str], wanted: tuple[str, ...]) -> str | None:
    for n in names:
        if n.rsplit("/", 1)[-1].lower() in wanted:
            return n
    return None


def read_phyphox(path) -> Recording:
    """Read a phyphox export into a :class:`Recording`.

    Parameters
    ----------
    path : str or Path
        A phyphox export zip, the folder it unpacks to, or one ``Raw Data.csv`` (or any
        single sensor CSV). A zip may hold the export at its root or in one sub-folder.
    Returns
    -------
    Recording

    Raises
    ------
    FileNotFoundError
        The path does not exist.
    PhyphoxFormatError
        A sensor file is missing, malformed, empty, has text where a number belongs, or
        has times running backwards. The message names the file, the line and the problem.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file or folder")
    if path.is_file() and not zipfile.is_zipfile(path):
        return _read_single_csv(path)
    src = _Source(path)
    names = src.names()
    csvs = [n for n in names if n.lower().endswith(".csv") and "/meta/" not in "/" + n.lower()]
    if not csvs:
        raise PhyphoxFormatError(f"{path}: holds no phyphox export (no sensor CSV files found)")
    # The export may sit in a sub-folder of the zip: use the folder of the first sensor file.
    acc_name = _find(csvs, _ACCEL_NAMES)
    gyr_name = _find(csvs, _GYRO_NAMES)
    raw_name = _find(csvs, ("raw data.csv",))
    tables: dict[str, _Table] = {}
    for name in (acc_name, gyr_name, raw_name):
        if name is not None:
            tab = _parse_csv(src.read_text(name), src.label(name))
            tables.setdefault(_kind_of(tab), tab)
    loc_name = _find(csvs, _LOC_NAMES)
    anchor = acc_name or gyr_name or raw_name or loc_name or csvs[0]
    prefix = anchor[: len(anchor) - len(anchor.rsplit("/", 1)[-1])]
    missing = [s for s, k in (("accelerometer", "accel"), ("gyroscope", "gyro"))
               if k not in tables]
    if missing:
        raise PhyphoxFormatError(
            f"{path}: missing sensor file(s) for {', '.join(missing)} "
            f"(looked for {', '.join(n.title() for n in _ACCEL_NAMES[:1] + _GYRO_NAMES)}; "
            f"found {', '.join(sorted(n.rsplit('/', 1)[-1] for n in csvs))})")
    gnss = None
    if loc_name is not None:
        gnss = _gnss(_parse_csv(src.read_text(loc_name), src.label(loc_name),
                                missing_minus_one=(4, 5)))
    device, start_unix, pauses = _read_meta(src, prefix)
    ta, acc = _xyz(tables["accel"], ("m/s^2", "m/s²", "m/s2"))
    tg, gyr = _xyz(tables["gyro"], ("rad/s",))
    return Recording(ta, acc, tg, gyr, gnss, device, start_unix, pauses, str(path))


def _read_single_csv(path: Path) -> Recording:
    raw = path.read_bytes()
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
    path = Path(path)
    raw = path.read_bytes()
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


# ----------------------------------------------------------------------------- writing
_HEADERS = {
    "ios": {
        "accel": ["Time (s)", "X (m/s^2)", "Y (m/s^2)", "Z (m/s^2)"],
        "gyro": ["Time (s)", "X (rad/s)", "Y (rad/s)", "Z (rad/s)"],
        "location": ["Time (s)", "Latitude (°)", "Longitude (°)", "Height (m)", "Velocity (m/s)",
                     "Direction (°)", "Horizontal Accuracy (m)", "Vertical Accuracy (°)"],
    },
    "android": {
        "accel": ["Time (s)", "Acceleration x (m/s^2)", "Acceleration y (m/s^2)",
                  "Acceleration z (m/s^2)"],
        "gyro": ["Time (s)", "Gyroscope x (rad/s)", "Gyroscope y (rad/s)", "Gyroscope z (rad/s)"],
        "location": ["Time (s)", "Latitude (°)", "Longitude (°)", "Height (m)", "Velocity (m/s)",
                     "Direction (°)", "Horizontal Accuracy (m)", "Vertical Accuracy (m)"],
    },
}


def _strip_exponents(text: str) -> str:
    """'1.0E-02' -> '1.0E-2', '1.0E+00' -> '1.0E0', '1.0E+12' -> '1.0E12' (phyphox style).
    Plain replacements: a regular expression is ten times slower on a 10 MB export."""
    return text.replace("E+00", "E0").replace("E+0", "E").replace("E-0", "E-").replace("E+", "E")


def _format_table(header: list[str], data: np.ndarray, d: _Dialect) -> str:
    """phyphox's number style: 10 significant digits, exponent without padding (1.0E-2)."""
    row = d.sep.join(["%.9E"] * data.shape[1])
    lines = ['%s' % d.sep.join(f'"{h}"' for h in header)]
    # one C-level format over all values (a Python loop over rows is 10x slower)
    body = ("\n".join([row] * data.shape[0])) % tuple(np.asarray(data, float).ravel().tolist())
    body = _strip_exponents(body).replace("NAN", "NaN").replace("INF", "Inf")
    if d.decimal == ",":
        body = body.replace(".", ",")
    lines.append(body)
    # iOS exports end without a trailing newline; we do the same.
    return "\n".join(lines)


def write_phyphox(recording: Recording, path, *, dialect: str = "comma",
                  platform: Literal["ios", "android"] = "ios", overwrite: bool = False) -> Path:
    """Write ``recording`` as a phyphox export: a folder, or a zip when ``path`` ends in ``.zip``.

    The export holds ``Accelerometer.csv``, ``Gyroscope.csv``, ``Location.csv`` (when there is
    GNSS), ``meta/device.csv`` and ``meta/time.csv``, with the headers of the chosen platform.
    Missing GNSS speed and direction are written as ``-1``, as phyphox does.

    Parameters
    ----------
    recording : Recording
    path : str or Path
        Target folder or ``.zip``; refused if it exists, unless ``overwrite``.
    dialect : {'comma', 'tab', 'semicolon', 'tab-decimal-comma', 'semicolon-decimal-comma'}
    platform : {'ios', 'android'}
        Which header names to write.

    Returns
    -------
    Path
        The written path.
    """
    if dialect not in DIALECTS:
        raise ValueError(f"dialect must be one of {sorted(DIALECTS)} (got {dialect!r})")
    if platform not in _HEADERS:
        raise ValueError(f"platform must be one of {sorted(_HEADERS)} (got {platform!r})")
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: already exists; pass overwrite=True to replace it")
    d = DIALECTS[dialect]
    h = _HEADERS[platform]
    files: dict[str, str] = {
        "Accelerometer.csv": _format_table(
            h["accel"], np.column_stack([recording.accel_time_s, recording.accel_b]), d),
        "Gyroscope.csv": _format_table(
            h["gyro"], np.column_stack([recording.gyro_time_s, recording.gyro_b]), d),
    }
    g = recording.gnss
    if g is not None:
        speed = np.where(np.isfinite(g.speed_mps), g.speed_mps, -1.0)
        head = np.where(np.isfinite(g.heading_deg), g.heading_deg, -1.0)
        files["Location.csv"] = _format_table(
            h["location"], np.column_stack([g.time_s, g.lat_deg, g.lon_deg, g.height_m, speed, head,
                                            g.h_accuracy_m, g.v_accuracy_m]), d)
    q = '"'
    dev = {"version": "1.1.16", "build": "0", "fileFormat": "1.15", **recording.device}
    files["meta/device.csv"] = "\n".join(
        [f"{q}property{q}{d.sep}{q}value{q}"] + [f"{q}{k}{q}{d.sep}{q}{v}{q}" for k, v in dev.items()])
    t_rows = [f'"event"{d.sep}"experiment time"{d.sep}"system time"{d.sep}"system time text"']
    start = recording.start_unix_s if recording.start_unix_s is not None else 0.0
    events = [("START", 0.0)]
    for a, b in recording.pauses:
        events += [("PAUSE", a), ("START", b)]
    for ev, t in events:
        t_exp = _strip_exponents("%.9E" % t)
        t_sys = "%.3f" % (start + t)
        if d.decimal == ",":
            t_exp, t_sys = t_exp.replace(".", ","), t_sys.replace(".", ",")
        t_rows.append(f'"{ev}"{d.sep}{t_exp}{d.sep}{t_sys}{d.sep}""')
    files["meta/time.csv"] = "\n".join(t_rows)
    if path.suffix.lower() == ".zip":
        tmp = path.with_name(path.name + ".part")
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for name, text in files.items():
                z.writestr(name, text.encode("utf-8"))
        tmp.replace(path)
    else:
        path.mkdir(parents=True, exist_ok=True)
        (path / "meta").mkdir(exist_ok=True)
        for name, text in files.items():
            (path / name).write_bytes(text.encode("utf-8"))
    return path
