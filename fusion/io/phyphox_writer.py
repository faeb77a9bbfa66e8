"""Write a Recording as a phyphox export (any of the five dialects, iOS or Android headers)."""
from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Literal

import numpy as np

from ._format import DIALECTS, _Dialect
from .recording import Recording

__all__ = ["write_phyphox"]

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
        # overwriting: no file of an earlier export may stay to be read with this one
        for stale in ("Accelerometer.csv", "Gyroscope.csv", "Location.csv", "meta/device.csv", "meta/time.csv"):
            if stale not in files and (path / stale).is_file():
                (path / stale).unlink()
        for name, text in files.items():
            (path / name).write_bytes(text.encode("utf-8"))
    return path
