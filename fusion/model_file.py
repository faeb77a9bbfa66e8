"""The saved-model folder of a :class:`fusion.RoutePositioner`, checked field by field.

A model folder holds ``positioner.json`` (this module's schema), ``route.csv`` and the
segmentor's own file. Everything read from it is validated before use, and every failure
is a ``ValueError`` (``FileNotFoundError`` for a missing file) that names the file and the
key: a model folder may come from anyone.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["FORMAT", "MODEL_FILES", "SEGMENTOR_FILES", "read_manifest", "check_class_prior", "file_sha1"]

#: the version of ``positioner.json`` this library writes and reads (6: the axle echo's
#: ``wheelbase`` and ``config.axle_echo``, which a reader of format 5 would refuse as unknown;
#: 7: ``config.min_train_speed_mps`` and ``config.joint.still_speed_mps``, likewise for 6;
#: 8: ``config.joint.start_from_profile``, likewise for 7; 9: ``train_rate_hz``, likewise for 8;
#: 10: ``config.axle_echo`` a mode, 'auto', 'on' or 'off', not a bool, which 9 would refuse;
#: 11: ``config.joint.profile_trust_sd_mps`` and the speed's ``accel_tail_*``, likewise for 10;
#: 12: ``config.joint.control_sd_mps2``, likewise for 11; 13: ``config.joint.level_per_reading``,
#: likewise for 12)
FORMAT = 13
#: formats this library reads (a format-5 file is one without the axle echo; a format-5 or 6
#: file is read as it was trained and tuned: its segmentor learned every window, and its filter
#: hears the segmentor at every speed, ``still_speed_mps = 0``; a file of format 7 or older
#: starts its filter at any speed up to 30 m/s, ``start_from_profile = False``; a file of
#: format 8 or older does not know its training rate, and its recordings are not checked
#: against it. Formats 9 and older were trained with P's gravity norm the median of all the
#: blocks' norms: their level frames differ from today's by tenths of a degree, and they are
#: read. A file of format 9 or older holds ``axle_echo`` as a bool, read as 'on' or 'off'; a
#: format-5 file, which has none, is 'off'. A file of format 10 or older pulls its speed
#: towards the profile at the full rate whatever the dead reckoning knows,
#: ``profile_trust_sd_mps = 0``, and its speed's random walk has no wide part, ``accel_tail_prob = 0``.
#: A file of format 11 or older walks its speed without the dead reckoning's change as a
#: control input, ``control_sd_mps2 = 0``; it was tuned on window speeds averaged over each
#: window, and is now fed the speed over each step, so its tuned floor may no longer be best.
#: A file of format 12 or older hears the dead reckoning's level at every window,
#: ``level_per_reading = False``, as it was tuned)
READ_FORMATS = (5, 6, 7, 8, 9, 10, 11, 12, 13)
#: formats it knows but no longer reads, and why
RETIRED_FORMATS = {
    2: "its segmentor was trained on windows of the old preprocessing (a gravity estimate from "
       "each sample's norm, replaced in format 4 by quasi-static blocks)",
    3: "its segmentor was trained on windows of the old preprocessing (a gravity estimate from "
       "each sample's norm, replaced in format 4 by quasi-static blocks)",
    4: "its road-profile weight (vibration_gain) was tuned for the old relative likelihood; format 5 "
       "matches against a likelihood ratio learned with the vibration map (and an off-route state)",
}
#: the segmentor file each kind is saved to
SEGMENTOR_FILES = {"CNNSegmentor": "segmentor.pt", "ForestSegmentor": "segmentor.skops"}
#: the files a model folder holds (``save`` will not overwrite them without ``overwrite=True``)
MODEL_FILES = ("positioner.json", "route.csv") + tuple(SEGMENTOR_FILES.values())

_REQUIRED = {"format": int, "segmentor": str, "segmentor_file": str, "config": dict, "class_prior": list,
             "route_name": str, "route_length_m": (int, float), "route_fingerprint": str}
_OPTIONAL = {"tuning": (dict, type(None)), "speed_profile": (dict, type(None)), "segmentor_sha1": (str, type(None)),
             "speed_scale": (float, int), "speed_scale_spread": (float, int), "vibration_map": (dict, type(None)),
             "wheelbase": (list, type(None)), "train_rate_hz": (float, int, type(None))}


def read_manifest(path: Path) -> dict:
    """Read and check ``positioner.json`` in the model folder ``path``."""
    mf = Path(path) / "positioner.json"
    if not mf.is_file():
        raise FileNotFoundError(f"{path}: no positioner.json (not a saved RoutePositioner)")
    if mf.stat().st_size > 16 << 20:
        raise ValueError(f"{mf}: larger than 16 MB, not a positioner manifest")
    try:
        meta = json.loads(mf.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"{mf}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{mf}: invalid JSON at line {exc.lineno}, column {exc.colno} ({exc.msg})") from None
    except (RecursionError, ValueError, OverflowError) as exc:   # nesting or numbers beyond reason
        raise ValueError(f"{mf}: not a positioner manifest ({type(exc).__name__})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{mf}: expected a JSON object, got {type(meta).__name__}")
    missing = sorted(set(_REQUIRED) - set(meta))
    if missing:
        raise ValueError(f"{mf}: missing key(s) {missing}")
    extra = sorted(set(meta) - set(_REQUIRED) - set(_OPTIONAL))
    if extra:
        raise ValueError(f"{mf}: unknown key(s) {extra} (allowed: {sorted({**_REQUIRED, **_OPTIONAL})})")
    for k, typ in {**_REQUIRED, **_OPTIONAL}.items():
        if k in meta and (not isinstance(meta[k], typ) or isinstance(meta[k], bool)):
            raise ValueError(f"{mf}: key {k!r} has a {type(meta[k]).__name__}, expected "
                             f"{getattr(typ, '__name__', typ)}")
    if meta["format"] in RETIRED_FORMATS:
        raise ValueError(f"{mf}: format {meta['format']} is no longer read: "
                         f"{RETIRED_FORMATS[meta['format']]}; train the model again with this version")
    if meta["format"] not in READ_FORMATS:
        raise ValueError(f"{mf}: format {meta['format']} is not supported (this library reads formats "
                         f"{', '.join(map(str, READ_FORMATS))})")
    if meta["segmentor"] not in SEGMENTOR_FILES:
        raise ValueError(f"{mf}: key 'segmentor' is {meta['segmentor']!r}, expected one of {sorted(SEGMENTOR_FILES)}")
    if meta["segmentor_file"] != SEGMENTOR_FILES[meta["segmentor"]]:
        raise ValueError(f"{mf}: key 'segmentor_file' is {meta['segmentor_file']!r}, expected "
                         f"{SEGMENTOR_FILES[meta['segmentor']]!r} for a {meta['segmentor']}")
    L = meta["route_length_m"]
    if not (isinstance(L, float) or abs(L) < 1e15) or not (math.isfinite(L) and L > 0):
        raise ValueError(f"{mf}: key 'route_length_m' must be a positive length (got {L!r})")
    sha = meta.get("segmentor_sha1")
    if sha is not None and not (isinstance(sha, str) and len(sha) == 40):
        raise ValueError(f"{mf}: key 'segmentor_sha1' must be a 40-character hex digest")
    return meta


def file_sha1(path: Path) -> str:
    import hashlib

    h = hashlib.sha1()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def check_class_prior(prior, n_segments: int, where) -> np.ndarray:
    """The class prior: ``n_segments`` finite positive numbers that sum to 1."""
    try:
        p = np.asarray(prior, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{where}: key 'class_prior' must be a list of numbers") from None
    if p.shape != (n_segments,):
        raise ValueError(f"{where}: key 'class_prior' has {p.size} entries but the model has {n_segments} segments")
    if not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise ValueError(f"{where}: key 'class_prior' must hold finite positive probabilities "
                         f"(found {p[~(np.isfinite(p) & (p > 0))][:3].tolist()})")
    if abs(p.sum() - 1.0) > 1e-6:
        raise ValueError(f"{where}: key 'class_prior' sums to {p.sum():.6g}, not 1")
    return p
