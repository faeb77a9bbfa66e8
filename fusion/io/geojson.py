"""Tracks as GeoJSON (RFC 7946): drop the file into QGIS or geojson.io.

Each window is a ``Point`` (longitude, latitude) at its reported position (the posterior
median) with its time, distance along the route (median and mean), sigma, the 5 % and 95 % quantiles, speed, the chance of being on the route (rather than
off it beside that place: a detour, a car park) and whether the belief has several modes; each
window's ±2-sigma stretch of the route (about the mean) is a ``LineString`` beside it (``"kind": "band"``),
so that the uncertainty shows as a stretch of road, not a circle.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["track_to_geojson", "write_geojson"]


def _coords(lat, lon):
    return [[round(float(b), 7), round(float(a), 7)] for a, b in zip(np.atleast_1d(lat), np.atleast_1d(lon))]


def track_to_geojson(track, route, *, bands: bool = True, name: str | None = None) -> dict:
    """A FeatureCollection of the track's windows, each at its reported position (the
    posterior median), and their ±2-sigma stretches of the route about the mean."""
    lat, lon = route.at(track.s_m)
    lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    feats = []
    for k in range(len(track)):
        props = {"kind": "fix", "window": k, "time_s": float(track.time_s[k]), "s_m": float(track.s_m[k]),
                 "s_mean_m": float(track.s_mean_m[k]), "s_sd_m": float(track.s_sd_m[k]), "s_q05_m": float(track.s_q05_m[k]),
                 "s_q95_m": float(track.s_q95_m[k]), "speed_mps": float(track.speed_mps[k]),
                 "multimodal": bool(track.multimodal[k]), "segment_hmm": int(track.segment_hmm[k]),
                 "on_route_prob": (None if track.on_route_prob is None
                                   else round(float(track.on_route_prob[k]), 6))}
        feats.append({"type": "Feature", "geometry": {"type": "Point", "coordinates": _coords(lat[k], lon[k])[0]},
                      "properties": props})
        if bands:
            a = max(0.0, track.s_mean_m[k] - 2 * track.s_sd_m[k])
            b = min(route.length_m, track.s_mean_m[k] + 2 * track.s_sd_m[k])
            la, lo = route.polyline_between(a, b)
            feats.append({"type": "Feature", "geometry": {"type": "LineString", "coordinates": _coords(la, lo)},
                          "properties": {"kind": "band", "window": k, "time_s": float(track.time_s[k]),
                                         "from_m": float(a), "to_m": float(b)}})
    out = {"type": "FeatureCollection", "features": feats}
    if name:
        out["name"] = name
    return out


def write_geojson(track, route, path, *, bands: bool = True, overwrite: bool = False) -> Path:
    """Write :func:`track_to_geojson` to ``path`` (refused if it exists, unless ``overwrite``)."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: already exists; pass overwrite=True to replace it")
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(track_to_geojson(track, route, bands=bands, name=track.source)), encoding="utf-8")
    tmp.replace(path)
    return path
