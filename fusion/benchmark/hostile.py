"""Hostile-input run of the reader: seeded random mutations of a phyphox export (bytes
flipped, cut, inserted, lines deleted; as a folder and as a zip), counted by outcome.

Every case must end as an accepted recording or a :class:`fusion.PhyphoxFormatError`
naming the file; anything else is counted as ``undocumented`` with its type.
"""
from __future__ import annotations

import io
import tempfile
import warnings
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np

from ..io.phyphox import PhyphoxFormatError, PhyphoxWarning, read_phyphox, write_phyphox

FILES = ("Accelerometer.csv", "Gyroscope.csv", "Location.csv", "meta/time.csv", "meta/device.csv")


def _base(real: Path | None):
    """The export to mutate: a real one when given, else a simulated 60 s drive."""
    if real is not None and real.is_dir():
        return {n: (real / n).read_bytes() for n in FILES if (real / n).is_file()}
    from ..io.recording import GnssTrack, Recording

    rng = np.random.default_rng(0)
    n = 6000
    t = np.cumsum(np.full(n, 0.01) + rng.uniform(-1e-4, 1e-4, n))
    acc = rng.normal(0, 0.3, (n, 3)) + [0.0, 0.0, 9.81]
    gyr = rng.normal(0, 0.02, (n, 3))
    tf = np.arange(0.0, 60.0)
    g = GnssTrack(tf, 47.68 + 1e-5 * tf, 17.65 + 2e-5 * tf, np.full(tf.size, 110.0), np.full(tf.size, 2.0),
                  np.full(tf.size, 45.0), np.full(tf.size, 6.5), np.full(tf.size, 6.5))
    with tempfile.TemporaryDirectory() as d:
        out = write_phyphox(Recording(t, acc, t + 0.002, gyr, g, {"deviceModel": "x"}, 1.7e9), Path(d) / "e")
        return {n: (out / n).read_bytes() for n in FILES}


def _mutate(data: bytes, rng) -> bytes:
    if not data:
        return data
    i = int(rng.integers(len(data)))
    op = rng.integers(4)
    if op == 0:
        return data[:i] + bytes([data[i] ^ int(rng.integers(1, 256))]) + data[i + 1:]
    if op == 1:
        return data[:i]
    if op == 2:
        return data[:i] + bytes([int(rng.choice(list(b',;\t\n"-.eE9xN')))]) + data[i:]
    lines = data.split(b"\n")
    k = int(rng.integers(len(lines)))
    return b"\n".join(lines[:k] + lines[k + 1:])


def run(n_cases: int = 1000, *, seed: int = 0, real: Path | None = None) -> dict:
    rng = np.random.default_rng(seed)
    base = _base(real)
    names = sorted(base)
    outcomes = Counter()
    examples = {}
    with tempfile.TemporaryDirectory() as d:
        for case in range(n_cases):
            files = dict(base)
            for _ in range(int(rng.integers(1, 4))):
                k = names[int(rng.integers(len(names)))]
                files[k] = _mutate(files[k], rng)
            root = Path(d) / f"c{case}"
            if rng.random() < 0.5:
                target = root.with_suffix(".zip")
                buf = io.BytesIO()
                with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
                    for n, b in files.items():
                        z.writestr(n, b)
                data = buf.getvalue()
                if rng.random() < 0.3:   # damage the zip itself
                    data = _mutate(data, rng)
                target.write_bytes(data)
            else:
                target = root
                for n, b in files.items():
                    (target / n).parent.mkdir(parents=True, exist_ok=True)
                    (target / n).write_bytes(b)
            try:
                with warnings.catch_warnings(record=True) as w:
                    warnings.simplefilter("always", PhyphoxWarning)
                    read_phyphox(target)
                key = "accepted with a warning" if any(issubclass(x.category, PhyphoxWarning) for x in w) \
                    else "accepted"
            except PhyphoxFormatError as exc:
                key = "PhyphoxFormatError" if str(target) in str(exc) else "PhyphoxFormatError without the file"
            except Exception as exc:  # noqa: BLE001 - what we are looking for
                key = f"undocumented {type(exc).__name__}"
                examples.setdefault(key, str(exc)[:200])
            outcomes[key] += 1
    return {"cases": n_cases, "seed": seed, "base": str(real) if real else "simulated 60 s export",
            "outcomes": dict(outcomes), "examples": examples}


def format_table(res: dict) -> str:
    lines = [f"hostile reader run: {res['cases']} mutated exports of {res['base']} (seed {res['seed']})"]
    for k, v in sorted(res["outcomes"].items(), key=lambda kv: -kv[1]):
        lines.append(f"  {k:40s} {v:6d}")
    for k, v in res["examples"].items():
        lines.append(f"  e.g. {k}: {v}")
    return "\n".join(lines)
