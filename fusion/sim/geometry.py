"""Route geometry for the simulator: routes drawn like city streets, and curvature.

Routes are built in a local ENU plane and handed out as latitude/longitude, so that results
can be drawn on a map and users can give routes of their own.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pymap3d
from scipy.ndimage import gaussian_filter1d

from ..route import Route

__all__ = ["RouteGeometry", "city_route", "scooter_route", "geometry_of"]


class RouteGeometry(NamedTuple):
    """A route resampled every ``ds_m`` with its curvature and its intersections."""

    route: Route
    s_m: np.ndarray          # (n,) along-track grid, m
    east_m: np.ndarray       # (n,)
    north_m: np.ndarray      # (n,)
    yaw: np.ndarray          # (n,) direction of travel, rad counter-clockwise from east
    curvature: np.ndarray    # (n,) 1/m, + left
    intersections_m: np.ndarray  # along-track places of intersections (turns and crossings)


def _arc_polyline(legs, turn_radii, ds=1.0):
    """Points of a path of straight legs joined by circular arcs.

    ``legs``: list of (length_m, turn_rad after the leg); ``turn_radii``: one radius per turn.
    """
    x, y, yaw = 0.0, 0.0, 0.0
    pts = [(x, y)]
    corners = []
    s = 0.0
    for (L, turn), R in zip(legs, turn_radii):
        n = max(1, int(L / ds))
        for _ in range(n):
            x += L / n * np.cos(yaw)
            y += L / n * np.sin(yaw)
            pts.append((x, y))
        s += L
        if turn != 0.0:
            arc = abs(turn) * R
            m = max(2, int(arc / ds))
            for _ in range(m):
                yaw += turn / m
                x += arc / m * np.cos(yaw)
                y += arc / m * np.sin(yaw)
                pts.append((x, y))
            corners.append(s + arc / 2)
            s += arc
        else:
            corners.append(s)
    return np.asarray(pts), np.asarray(corners)


def _to_route(pts, origin, name):
    lat, lon, _ = pymap3d.enu2geodetic(pts[:, 0], pts[:, 1], 0.0, *origin)
    return Route.from_latlon(lat, lon, name=name)


def city_route(rng: np.random.Generator, length_m: float = 5919.0, *,
               origin=(32.7940, 34.9896, 0.0), name: str = "car-city") -> tuple[Route, np.ndarray]:
    """A city route of about ``length_m``: blocks of 60-350 m, right-angle turns with 8-20 m
    corner radii, some gentle bends; returns the route and the along-track places of its
    intersections (every block end, turned or not)."""
    legs, radii = [], []
    total = 0.0
    while total < length_m:
        L = rng.uniform(60.0, 350.0)
        u = rng.random()
        turn = (np.pi / 2 if u < 0.25 else -np.pi / 2 if u < 0.5 else
                rng.uniform(-0.5, 0.5) if u < 0.6 else 0.0)
        R = rng.uniform(8.0, 20.0) if abs(turn) > 1.0 else rng.uniform(40.0, 150.0)
        legs.append((L, turn))
        radii.append(R)
        total += L + abs(turn) * R
    pts, corners = _arc_polyline(legs, radii)
    route = _to_route(pts, origin, name)
    scale = length_m / route.length_m
    # trim (or stretch the last leg) so that the length is as asked
    e, n = route.enu()
    if scale < 1.0:
        s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(e), np.diff(n)))])
        keep = s <= length_m
        e_end, n_end = route.enu_at(length_m)
        pts2 = np.column_stack([np.r_[e[keep], e_end], np.r_[n[keep], n_end]])
        route = _to_route(pts2, origin, name)
    return route, corners[corners < route.length_m - 20.0]


def scooter_route(rng: np.random.Generator, length_m: float = 917.0, *,
                  origin=(32.8180, 34.9990, 0.0), name: str = "scooter-mixed") -> tuple[Route, np.ndarray]:
    """A short e-scooter route: shorter blocks, tighter corners (4-8 m)."""
    legs, radii = [], []
    total = 0.0
    while total < length_m:
        L = rng.uniform(50.0, 200.0)
        u = rng.random()
        turn = np.pi / 2 if u < 0.35 else -np.pi / 2 if u < 0.7 else rng.uniform(-0.4, 0.4)
        R = rng.uniform(4.0, 8.0) if abs(turn) > 1.0 else rng.uniform(20.0, 60.0)
        legs.append((L, turn))
        radii.append(R)
        total += L + abs(turn) * R
    pts, corners = _arc_polyline(legs, radii, ds=0.5)
    route = _to_route(pts, origin, name)
    if route.length_m > length_m:
        e, n = route.enu()
        s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(e), np.diff(n)))])
        keep = s <= length_m
        e_end, n_end = route.enu_at(length_m)
        route = _to_route(np.column_stack([np.r_[e[keep], e_end], np.r_[n[keep], n_end]]), origin, name)
    return route, corners[corners < route.length_m - 10.0]


def geometry_of(route: Route, *, ds_m: float = 0.5, smooth_m: float = 4.0,
                intersections_m=None) -> RouteGeometry:
    """Resample a route and compute its curvature (heading change per metre, smoothed
    over ``smooth_m``). Intersections default to the places where the heading turns by more
    than 45 degrees within 40 m."""
    s = np.arange(0.0, route.length_m, ds_m)
    e, n = route.enu_at(s)
    de, dn = np.gradient(e, ds_m), np.gradient(n, ds_m)
    yaw = np.unwrap(np.arctan2(dn, de))
    yaw_s = gaussian_filter1d(yaw, smooth_m / ds_m, mode="nearest")
    kappa = np.gradient(yaw_s, ds_m)
    if intersections_m is None:
        w = int(40.0 / ds_m)
        turn = np.abs(yaw_s[w:] - yaw_s[:-w]) > np.pi / 4
        idx = np.flatnonzero(np.diff(turn.astype(int)) == 1) + w // 2
        intersections_m = s[idx]
    return RouteGeometry(route, s, e, n, yaw_s, kappa, np.asarray(intersections_m, float))
