"""Route files: a CSV of latitude/longitude points, or a GeoJSON LineString."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

__all__ = ["read_route_points"]


def read_route_points(path) -> tuple[np.ndarray, np.ndarray]:
    """(lat_deg, lon_deg) from a ``.csv`` (columns lat, lon; a header is optional) or a
    ``.geojson``/``.json`` holding a LineString (a Feature, a FeatureCollection's first
    LineString, or a bare geometry; GeoJSON orders coordinates as lon, lat)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such route file")
    text = path.read_text(encoding="utf-8-sig")
    if path.suffix.lower() in (".geojson", ".json"):
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
        geom = _find_linestring(obj)
        if geom is None:
            raise ValueError(f"{path}: no GeoJSON LineString found")
        coords = np.asarray(geom["coordinates"], dtype=float)
        if coords.ndim != 2 or coords.shape[1] < 2:
            raise ValueError(f"{path}: LineString coordinates must be [lon, lat] pairs")
        return coords[:, 1], coords[:, 0]
    rows = [r for r in csv.reader(text.splitlines()) if r and any(c.strip() for c in r)]
    if not rows:
        raise ValueError(f"{path}: the route file is empty")
    lat_col, lon_col, start = 0, 1, 0
    try:
        float(rows[0][0])
    except ValueError:
        head = [c.strip().lower() for c in rows[0]]
        lat_col = next((i for i, c in enumerate(head) if c.startswith("lat")), 0)
        lon_col = next((i for i, c in enumerate(head) if c.startswith(("lon", "lng"))), 1)
        start = 1
    lat, lon = [], []
    for k, r in enumerate(rows[start:], start=start + 1):
        try:
            lat.append(float(r[lat_col]))
            lon.append(float(r[lon_col]))
        except (ValueError, IndexError):
            raise ValueError(f"{path}: line {k}: expected latitude and longitude numbers, got {r}") from None
    return np.asarray(lat), np.asarray(lon)


def _find_linestring(obj):
    if not isinstance(obj, dict):
        return None
    t = obj.get("type")
    if t == "LineString":
        return obj
    if t == "Feature":
        return _find_linestring(obj.get("geometry"))
    if t == "FeatureCollection":
        for f in obj.get("features", []):
            g = _find_linestring(f)
            if g is not None:
                return g
    return None
