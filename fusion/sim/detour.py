"""A drive that leaves the route and comes back: a detour round a block.

The vehicle drives the route to ``leave_m``, turns off (right, by default), drives round
the block on streets of their own surface, and turns back onto the route at
``rejoin_m``, further on, then drives the rest of the route::

        leave_m          rejoin_m = leave_m + across_m + 4 R
    ----->-----+               +----->-----  the route
               |               |
               | side_m        |             (arcs of radius R at the four corners: the
               +-------->------+              far street lies side_m + 2 R from the route)
                   across_m

The block's streets get a road drawn like the route's (:func:`fusion.sim.road.make_road`),
so they shake the car as a road it was never trained on would. The route's stretch that
is bypassed must be straight (within 10° over it), so that the block closes; the caller
picks it with :func:`straight_stretches`. What the vehicle, phone and driver are, and the
route's own surface and traffic, come from a :class:`fusion.sim.campaign.World`.
"""
from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

import numpy as np

from ..route import Route
from .campaign import World
from .drive import DriveTruth, simulate_drive
from .driver import TrafficPlan
from .geometry import _arc_polyline, _to_route, geometry_of
from .road import RoadSurface, VerticalProfile, make_road

__all__ = ["DetourDrive", "simulate_detour", "straight_stretches"]

#: corner radius of the block's turns, m
CORNER_R_M = 10.0


class DetourDrive(NamedTuple):
    """A simulated drive with a detour."""

    recording: object          #: the phone's recording (a :class:`fusion.io.Recording`)
    truth: DriveTruth          #: along the *route*: ``s_m`` is NaN while off it
    on_route: np.ndarray       #: (n,) bool, at the truth's times
    leave_m: float
    rejoin_m: float
    detour_m: float            #: the distance driven off the route, m
    off_s: tuple               #: (time it left, time it came back), s
    meta: dict


def straight_stretches(route: Route, length_m: float, *, max_turn_deg: float = 10.0,
                       margin_m: float = 300.0) -> np.ndarray:
    """Starts (m) of the stretches of ``length_m`` whose heading turns by at most
    ``max_turn_deg``, at least ``margin_m`` from both ends of the route, every 10 m."""
    g = geometry_of(route)
    starts = np.arange(margin_m, route.length_m - margin_m - length_m, 10.0)
    ok = []
    for a in starts:
        m = (g.s_m >= a) & (g.s_m <= a + length_m)
        yaw = g.yaw[m]
        if yaw.size and np.ptp(yaw) <= np.radians(max_turn_deg):
            ok.append(a)
    return np.asarray(ok)


def _path_road(road: RoadSurface, leave_m, rejoin_m, detour_m, rng) -> RoadSurface:
    """The route's surface to ``leave_m``, a new road of ``detour_m``, the route's from ``rejoin_m``."""
    dx = road.dx_m
    i_a, i_b = int(round(leave_m / dx)), int(round(rejoin_m / dx))
    other = make_road(detour_m, rng, kind="city", dx_m=dx, half_width_m=float(-road.y_m[0]),
                      dy_m=float(road.y_m[1] - road.y_m[0]))
    n_d = int(round(detour_m / dx))
    z = np.concatenate([road.z_m[:, :i_a], other.z_m[:, :n_d], road.z_m[:, i_b:]], axis=1)
    extra = detour_m - (rejoin_m - leave_m)
    feats = ([f for f in road.features if f.s_m < leave_m]
             + [replace(f, s_m=f.s_m + leave_m) for f in other.features]
             + [replace(f, s_m=f.s_m + extra) for f in road.features if f.s_m > rejoin_m])
    length = road.length_m + extra
    edges = np.concatenate([road.stretch_edges_m[road.stretch_edges_m < leave_m], [leave_m],
                            leave_m + other.stretch_edges_m[1:-1], [leave_m + detour_m],
                            road.stretch_edges_m[road.stretch_edges_m > rejoin_m] + extra])
    k_a = int(np.sum(road.stretch_edges_m < leave_m))
    k_b = int(np.searchsorted(road.stretch_edges_m, rejoin_m, side="right")) - 1
    classes = list(road.stretch_class[:k_a]) + list(other.stretch_class) + list(road.stretch_class[k_b:])
    classes = (classes + [classes[-1]] * len(edges))[:len(edges) - 1]
    vertical = None
    if road.vertical is not None:
        # the route's grade to the junction and from the rejoin, a street of one grade between
        v = road.vertical
        s_new = np.arange(0.0, length + v.dx_m, v.dx_m)
        s_old = np.where(s_new < leave_m, s_new, np.where(s_new > leave_m + detour_m, s_new - extra, np.nan))
        elev = v.elevation(np.nan_to_num(s_old))
        mid = np.isnan(s_old)
        z_a, z_b = v.elevation(leave_m), v.elevation(rejoin_m)
        elev[mid] = z_a + (z_b - z_a) * (s_new[mid] - leave_m) / detour_m
        vertical = VerticalProfile(v.dx_m, elev)
    return RoadSurface(length, dx, road.y_m, z, edges, classes, feats, vertical=vertical)


def simulate_detour(world: World, vehicle: int, rng: np.random.Generator, *, leave_m: float,
                    across_m: float = 150.0, side_m: float = 100.0, right: bool = True, phone: int = 0,
                    start_unix_s: float = 1.7e9, device_model: str = "SM-A217F") -> DetourDrive:
    """One drive of ``world``'s route by vehicle ``vehicle`` (its driver and mounting; the
    phone ``phone`` of the world's) that goes round a block from ``leave_m`` (module docstring).

    The block is ``side_m`` deep and ``across_m`` long; the route's stretch from
    ``leave_m`` to ``leave_m + across_m + 4 R`` must be straight (:func:`straight_stretches`).
    """
    route, R = world.route, CORNER_R_M
    rejoin_m = leave_m + across_m + 4 * R
    if not (50.0 <= leave_m and rejoin_m <= route.length_m - 50.0):
        raise ValueError(f"the detour {leave_m:.0f}-{rejoin_m:.0f} m must lie within the {route.length_m:.0f} m "
                         f"route, 50 m from its ends")
    g0 = geometry_of(route)
    m = (g0.s_m >= leave_m) & (g0.s_m <= rejoin_m)
    if np.ptp(g0.yaw[m]) > np.radians(10.0):
        raise ValueError(f"the route turns by {np.degrees(np.ptp(g0.yaw[m])):.0f} degrees between {leave_m:.0f} "
                         f"and {rejoin_m:.0f} m: a detour needs a straight stretch (straight_stretches)")
    turn = -np.pi / 2 if right else np.pi / 2
    pts, _ = _arc_polyline([(0.0, turn), (side_m, -turn), (across_m, -turn), (side_m, turn), (0.0, 0.0)],
                           [R, R, R, R, R], ds=1.0)
    e, n = route.enu()
    s_pts = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(e), np.diff(n)))])
    e_a, n_a = route.enu_at(leave_m)
    e_b, n_b = route.enu_at(rejoin_m)
    yaw = np.arctan2(n_b - n_a, e_b - e_a)
    c, s_ = np.cos(yaw), np.sin(yaw)
    block = np.column_stack([e_a + c * pts[:, 0] - s_ * pts[:, 1], n_a + s_ * pts[:, 0] + c * pts[:, 1]])
    path = np.vstack([np.column_stack([e[s_pts < leave_m - 1.0], n[s_pts < leave_m - 1.0]]), block[:-1],
                      [[e_b, n_b]], np.column_stack([e[s_pts > rejoin_m + 1.0], n[s_pts > rejoin_m + 1.0]])])
    path_route = _to_route(path, route.origin_deg, name=f"{route.name} with a detour")
    L_path = path_route.length_m
    detour_m = L_path - route.length_m + (rejoin_m - leave_m)
    extra = L_path - route.length_m
    # the route's intersections and traffic, moved onto the path; the block's corners are
    # intersections (without lights)
    inter = world.geom.intersections_m
    # (where each corner's arc begins)
    corners = leave_m + np.array([0.0, 0.5 * np.pi * R + side_m, np.pi * R + side_m + across_m,
                                  1.5 * np.pi * R + 2 * side_m + across_m])
    inter_p = np.sort(np.concatenate([inter[inter < leave_m], corners, inter[inter > rejoin_m] + extra]))
    geom = geometry_of(path_route, intersections_m=inter_p)
    tr = world.traffic

    def to_path(x):
        x = np.asarray(x, float)
        return np.where(x <= leave_m, x, np.where(x >= rejoin_m, x + extra, leave_m))
    edges = to_path(tr.limit_edges_m)
    edges[-1] = max(edges[-1], L_path + 1.0)
    lights = tr.lights_m[(tr.lights_m < leave_m) | (tr.lights_m > rejoin_m)]
    traffic = TrafficPlan(edges, tr.limit_mps, to_path(lights), tr.p_red)
    road = _path_road(world.road, leave_m, rejoin_m, detour_m, rng)
    drive = simulate_drive(geom, road, traffic, world.vehicles[vehicle], world.drivers[vehicle],
                           world.phones[phone], world.mounts[vehicle].jittered(rng), rng,
                           start_unix_s=start_unix_s, device_model=device_model)
    tp = drive.truth
    off = (tp.s_m > leave_m) & (tp.s_m < leave_m + detour_m)
    s_route = np.where(tp.s_m <= leave_m, tp.s_m, np.where(off, np.nan, tp.s_m - extra))
    truth = DriveTruth(tp.time_s, s_route, tp.lat_deg, tp.lon_deg, tp.speed_mps)
    t_off = tp.time_s[off]
    meta = dict(drive.meta, leave_m=float(leave_m), rejoin_m=float(rejoin_m), detour_m=float(detour_m))
    return DetourDrive(drive.recording, truth, ~off, float(leave_m), float(rejoin_m), float(detour_m),
                       (float(t_off[0]), float(t_off[-1])) if t_off.size else (np.nan, np.nan), meta)
