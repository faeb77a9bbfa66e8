"""One phyphox sensor CSV: its dialect sniffed, parsed into a table (with the row-level
checks that name the file and line), its kind and unit told from its columns, and the
GNSS table made into a track. :mod:`fusion.io.phyphox` finds the files of an export and
assembles a recording from them.
"""
from __future__ import annotations

import csv
import io
import re
import warnings
from dataclasses import dataclass

import numpy as np

from ._format import PhyphoxFormatError, PhyphoxWarning, _Dialect
from .recording import GnssTrack

#: tokens read as a missing value
_MISSING_TOKENS = {"", "nan", "-nan", "NaN".lower()}
#: Longest header line or field, characters.
MAX_HEADER_CHARS = 4096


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
    # (the first row with data tells the dialect: an edited file may hold blank lines, which
    # are skipped, their line numbers kept)
    first_row = next((ln for ln in lines[1:] if ln.strip()), None)
    dialect = _sniff(lines[0], first_row, label)
    try:
        header = next(csv.reader([lines[0]], delimiter=dialect.sep, skipinitialspace=True))
    except csv.Error as exc:
        raise PhyphoxFormatError(f"{label}: line 1: the header cannot be parsed ({exc})") from None
    header = [h.strip().strip('"').strip() for h in header]
    ncol = len(header)
    if len(lines) > 2 and not text.endswith(("\n", "\r")) and _cut_off(lines[-1], lines[-2], dialect.sep):
        # a file cut in the middle of its last number (a copy stopped, a disk full): phyphox
        # writes every number in scientific notation, so a last number without its exponent
        # lost digits (-2.634155005 read for -2.634155005E-2)
        warnings.warn(PhyphoxWarning(f"{label}: line {len(lines)}: the last line is cut off "
                                     f"({lines[-1][-40:]!r}): dropped"), stacklevel=4)
        lines.pop()
    if ncol < 2:
        raise PhyphoxFormatError(f"{label}: line 1: expected a time column and at least one value "
                                 f"column (got {ncol} column)")
    if first_row is None:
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
        if not row.strip():
            keep[i] = False
            continue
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
    if not (bad_rows or bad_cells):
        data = data[keep]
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


def _cut_off(last: str, prev: str, sep: str) -> bool:
    """Whether ``last`` (a file's last line, with no newline after it) looks cut off: one of its
    numbers lacks the exponent that the same column of the line before has, or ends in one."""
    a, b = last.split(sep), prev.split(sep)
    if len(a) != len(b):
        return False            # (a row short of cells is refused as truncated)
    x, y = a[-1].strip().strip('"').lower(), b[-1].strip().strip('"').lower()
    if x == "" and y != "":
        return True             # cut just after the separator
    for x, y in zip(a, b):
        x, y = x.strip().strip('"').lower(), y.strip().strip('"').lower()
        # (a number's first digits, or its digits and an unfinished exponent; not text or inf)
        if _NUMBER_PREFIX.match(x) and (x.endswith(("e", "e-", "e+")) or ("e" in y and "e" not in x)):
            return True
    return False


_NUMBER_PREFIX = re.compile(r"^[+-]?\d+([.,]\d*)?(e[+-]?)?$")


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
    if any(u in GYRO_UNITS for u in units):
        return "gyro"
    if any(u in ACCEL_UNITS for u in units):
        return "linear" if "linear" in words else "accel"
    raise PhyphoxFormatError(
        f"{table.label}: cannot tell which sensor this is from its header {table.header}")


#: the most rows, as a share, that may repeat the time stamp before them: real exports repeat
#: one now and then (0-2 in each of the five Győr exports); times rounded to a few digits (a
#: spreadsheet that saved the file again) repeat it in most rows
MAX_REPEATED_TIMES = 0.01


def _axis_of(name: str) -> str | None:
    """The axis a column's name gives (``'X (m/s^2)'``, ``'Gyroscope x (rad/s)'``: 'x'), or None."""
    m = re.search(r"(?:^|[\s_])([xyz])\s*(?:\(|$)", name.strip().lower())
    return m.group(1) if m else None


def _axis_columns(table: _Table) -> list[int]:
    """The columns of x, y and z: by their names where the header names all three (in any
    order), else the three after the time; a header whose names contradict that is refused."""
    names = table.header
    axes = {}
    for j in range(1, len(names)):
        a = _axis_of(names[j])
        if a is not None:
            axes.setdefault(a, j)
    if len(axes) == 3:
        return [axes["x"], axes["y"], axes["z"]]
    odd = [names[j] for j in range(1, 4) if re.search(r"abs|norm|betrag|magnitude", names[j].lower())]
    if odd or axes and any(axes.get(a, j) != j for a, j in zip("xyz", (1, 2, 3))):
        raise PhyphoxFormatError(f"{table.label}: the header {names} does not name the x, y and z axes "
                                 "in the columns after the time")
    return [1, 2, 3]


#: the units a sensor column may have, and the factor to the library's (phyphox writes m/s²
#: and rad/s; a file converted by another tool may hold g or degrees per second)
ACCEL_UNITS = {"m/s^2": 1.0, "m/s²": 1.0, "m/s2": 1.0, "g": 9.80665}
GYRO_UNITS = {"rad/s": 1.0, "deg/s": np.pi / 180.0, "°/s": np.pi / 180.0, "dps": np.pi / 180.0}


def _xyz(table: _Table, unit_options) -> tuple[np.ndarray, np.ndarray]:
    """Time and the x, y, z columns, in the library's unit (``unit_options``: unit -> factor;
    a unit other than the first is converted, with a warning)."""
    if table.data.shape[1] < 4:
        raise PhyphoxFormatError(
            f"{table.label}: expected a time column and 3 axes, got {table.data.shape[1]} columns "
            f"{table.header}")
    tu = _unit_of(table.header[0])
    if tu and tu not in ("s", "sec", "seconds"):
        raise PhyphoxFormatError(f"{table.label}: column 1 ({table.header[0]!r}) has unit {tu!r}; "
                                 "phyphox writes the time in seconds (s)")
    cols = _axis_columns(table)
    if cols != [1, 2, 3]:
        rest = [j for j in range(table.data.shape[1]) if j not in cols and j != 0]
        order = [0] + cols + rest
        table = _Table([table.header[j] for j in order], table.data[:, order], table.label)
    units = {_unit_of(table.header[j]) for j in range(1, 4)} - {""}
    for j in range(1, 4):
        u = _unit_of(table.header[j])
        if u and u not in unit_options:
            raise PhyphoxFormatError(
                f"{table.label}: column {j + 1} ({table.header[j]!r}) has unit {u!r}, expected one of "
                f"{list(unit_options)}")
    if len(units) > 1:
        raise PhyphoxFormatError(f"{table.label}: its axes have different units {sorted(units)}")
    base = next(iter(unit_options))
    factor = unit_options[next(iter(units))] if units else 1.0
    if factor != 1.0:
        warnings.warn(PhyphoxWarning(f"{table.label}: in {next(iter(units))}, converted to {base} (phyphox "
                                     f"writes {base})"), stacklevel=4)
    t = table.data[:, 0]
    d = np.diff(t)
    n_rep = int(np.count_nonzero(d == 0))
    if n_rep > max(2, MAX_REPEATED_TIMES * t.size):
        i = int(np.flatnonzero(d == 0)[0])
        raise PhyphoxFormatError(
            f"{table.label}: {n_rep} of {t.size} rows repeat the time before them (first at line {i + 3}, "
            f"{float(t[i + 1])!r} s): the times were rounded (a spreadsheet that saved the file again?), "
            "and the samples' times are lost")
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
            f"{table.label}: line {i + 2}: a sensor value is missing or not finite (NaN or inf); "
            f"{int(bad.sum())} of {bad.size} rows have one")
    return t, xyz * factor if factor != 1.0 else xyz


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
    # 0, 0 is where a receiver with no fix writes one (no road lies there)
    null = (lat == 0.0) & (lon == 0.0)
    if null.any():
        warnings.warn(PhyphoxWarning(f"{table.label}: {int(null.sum())} fix(es) at latitude 0, longitude 0 "
                                     f"(no fix) read as missing"), stacklevel=4)
        lat[null] = np.nan
        lon[null] = np.nan
    for c in cols[2:]:
        c[~np.isfinite(c) | (np.abs(c) > 1e7)] = np.nan
    # an accuracy below zero is a receiver's "unknown" (as -1 for the speed and the heading)
    for c in cols[5:7]:
        c[c < 0] = np.nan
    return GnssTrack(t, *cols, source=table.label)


def _rows(text: str, label: str) -> list[list[str]]:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines:
        return []
    sep = max((",", ";", "\t"), key=lines[0].count)
    try:
        return [r for r in csv.reader(lines, delimiter=sep)]
    except csv.Error as exc:
        raise PhyphoxFormatError(f"{label}: cannot be parsed as CSV ({exc})") from None
