"""Driving: speed along the route and the line within the lane, per driver and per drive.

Speed is planned on a distance grid: the lowest of the stretch's speed limit (scaled by
the driver's habit), the curvature limit ``sqrt(a_lat_max / |kappa|)`` and slow zones at
speed bumps, then a forward pass with the driver's acceleration limit and a backward pass
with the braking limit. Traffic lights at intersections are red with some probability and
hold the vehicle for a random time; traffic slows some stretches. The result is converted
to time and smoothed over a fraction of a second, which bounds the jerk.

Figures: urban cycles accelerate at up to 1.5–1.6 m/s² (WLTC class 3b low phase); design
braking 3.4 m/s², observed 3.1 m/s² at yellow onset (AASHTO; NCHRP 03-95); see
SIMULATION_FACTS.md §6.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.ndimage import gaussian_filter1d

from .geometry import RouteGeometry

__all__ = ["DriverParams", "draw_driver", "DriveMotion", "plan_drive", "TrafficPlan", "draw_traffic"]


@dataclass(frozen=True)
class DriverParams:
    name: str
    speed_factor: float     # x the posted limit
    a_lat_max: float        # m/s², comfort lateral acceleration in bends
    a_max: float            # m/s²
    b_max: float            # m/s², braking
    lane_sd_m: float        # spread of the line within the lane
    lane_corr_m: float      # correlation length of that line
    sidewalk_pref: float    # probability of the sidewalk where there is one (scooters)


def draw_driver(rng: np.random.Generator, kind: str = "car", name: str = "driver") -> DriverParams:
    if kind == "car":
        return DriverParams(name, rng.uniform(0.85, 1.1), rng.uniform(1.6, 3.0),
                            rng.uniform(1.0, 1.8), rng.uniform(1.6, 3.0), rng.uniform(0.12, 0.3),
                            rng.uniform(30.0, 90.0), 0.0)
    return DriverParams(name, rng.uniform(0.8, 1.05), rng.uniform(1.0, 2.0), rng.uniform(0.6, 1.2),
                        rng.uniform(1.0, 2.0), rng.uniform(0.3, 0.7), rng.uniform(10.0, 40.0),
                        rng.uniform(0.2, 0.8))


class TrafficPlan(NamedTuple):
    """The route's fixed traffic furniture: limits per stretch and signalised junctions."""

    limit_edges_m: np.ndarray
    limit_mps: np.ndarray
    lights_m: np.ndarray     # intersections with traffic lights
    p_red: float


def draw_traffic(geom: RouteGeometry, rng: np.random.Generator, kind: str = "car") -> TrafficPlan:
    L = geom.route.length_m
    edges = [0.0]
    while edges[-1] < L:
        edges.append(edges[-1] + rng.uniform(300.0, 1500.0))
    if kind == "car":
        limits = rng.choice([40 / 3.6, 50 / 3.6, 50 / 3.6, 60 / 3.6, 70 / 3.6], size=len(edges) - 1)
    else:
        limits = rng.choice([15 / 3.6, 20 / 3.6, 25 / 3.6], size=len(edges) - 1)
    inter = geom.intersections_m
    lights = inter[rng.random(inter.size) < (0.5 if kind == "car" else 0.3)]
    return TrafficPlan(np.asarray(edges), limits, lights, 0.35)


class DriveMotion(NamedTuple):
    """The vehicle's motion on a uniform clock."""

    time_s: np.ndarray
    s_m: np.ndarray          # along-track distance
    speed_mps: np.ndarray
    accel_mps2: np.ndarray   # forward
    lateral_m: np.ndarray    # offset from the route's centre line, + left
    on_sidewalk: np.ndarray  # bool


#: the spread of a drive's mean line within the lane, from drive to drive, m
LINE_OFFSET_SD_M = 0.2


def _smooth_along(s, sd, corr, rng):
    """A smooth random line over distance: white noise low-passed by a Gaussian of width
    ``corr / 2`` and scaled to standard deviation ``sd``. Unlike a random walk it has a
    derivative, so the heading it implies stays physical."""
    ds = s[1] - s[0]
    sig = max(1.0, 0.5 * corr / ds)
    pad = int(4 * sig)
    w = gaussian_filter1d(rng.normal(size=s.size + 2 * pad), sig, mode="wrap")[pad:pad + s.size]
    return sd * w / max(np.std(w), 1e-12)


def plan_drive(geom: RouteGeometry, traffic: TrafficPlan, driver: DriverParams,
               rng: np.random.Generator, *, rate_hz: float, bumps_m=(), sidewalk=None,
               start_wait_s: tuple = (3.0, 8.0), end_wait_s: tuple = (2.0, 5.0)) -> DriveMotion:
    """One drive's motion along the whole route, sampled at ``rate_hz``.

    The vehicle stands for a few seconds at the start and the end (the phone is started
    and stopped while parked), as in real recordings.
    """
    s = geom.s_m
    ds = s[1] - s[0]
    k = np.clip(np.searchsorted(traffic.limit_edges_m, s, side="right") - 1, 0, traffic.limit_mps.size - 1)
    habit = driver.speed_factor * rng.uniform(0.95, 1.05)  # this drive's mood
    v_max = traffic.limit_mps[k] * habit
    v_max = np.minimum(v_max, np.sqrt(driver.a_lat_max / np.maximum(np.abs(geom.curvature), 1e-6)))
    for b in bumps_m:
        v_max[np.abs(s - b) < 12.0] = np.minimum(v_max[np.abs(s - b) < 12.0], rng.uniform(3.5, 6.0))
    # traffic: a few slow stretches per drive
    for _ in range(rng.poisson(geom.route.length_m / 2500.0)):
        c = rng.uniform(0, geom.route.length_m)
        m = np.abs(s - c) < rng.uniform(30.0, 150.0)
        v_max[m] *= rng.uniform(0.3, 0.7)
    # stops: red lights, and now and then a crossing pedestrian
    stops = [float(x) for x in traffic.lights_m if rng.random() < traffic.p_red]
    stops += list(rng.uniform(50.0, geom.route.length_m - 50.0, rng.poisson(geom.route.length_m / 4000.0)))
    stops = sorted(stops)
    v_max = np.maximum(v_max, 0.5)
    stop_idx = np.clip(np.searchsorted(s, stops), 0, s.size - 1)
    v_max[stop_idx] = 0.0
    v_max[0] = v_max[-1] = 0.0
    a_max = driver.a_max * rng.uniform(0.9, 1.1)
    b_max = driver.b_max * rng.uniform(0.9, 1.1)
    v = v_max.copy()
    for i in range(1, s.size):
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2 * a_max * ds))
    for i in range(s.size - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * b_max * ds))
    # time at each grid point; dt = 2 ds / (v_i + v_i+1) is exact under constant acceleration
    vs = v[:-1] + v[1:]
    dt = np.where(vs > 1e-9, 2 * ds / np.maximum(vs, 1e-9), 0.0)
    t_grid = np.concatenate([[0.0], np.cumsum(dt)])
    # dwell times at the stops
    dwell = np.zeros(s.size)
    for i in stop_idx:
        dwell[i] += rng.uniform(5.0, 30.0)
    dwell[0] += rng.uniform(*start_wait_s)
    dwell[-1] += rng.uniform(*end_wait_s)
    t_arrive = t_grid + np.concatenate([[0.0], np.cumsum(dwell[:-1])])
    t_leave = t_arrive + dwell
    # s(t) is piecewise: constant during dwells, interpolated in between
    tt = np.ravel(np.column_stack([t_arrive, t_leave]))
    ss = np.repeat(s, 2)
    T = tt[-1]
    t = np.arange(0.0, T, 1.0 / rate_hz)
    s_t = np.interp(t, tt, ss)
    s_t = gaussian_filter1d(s_t, 0.35 * rate_hz, mode="nearest")  # bounded jerk
    s_t = np.maximum.accumulate(s_t)
    speed = np.gradient(s_t, t)
    accel = np.gradient(speed, t)
    # the line within the lane (and, for scooters, the choice of sidewalk)
    lat_s = _smooth_along(s, driver.lane_sd_m, driver.lane_corr_m, rng)
    # and each drive keeps a line of its own within the lane (traffic, parked cars, mood)
    lat_s = lat_s + rng.normal(0.0, LINE_OFFSET_SD_M)
    on_sw = np.zeros(s.size, bool)
    if sidewalk is not None:
        sw = np.interp(s, np.arange(sidewalk.size) * (geom.route.length_m / max(sidewalk.size - 1, 1)),
                       sidewalk.astype(float)) > 0.5
        # the rider decides per sidewalk stretch
        edges = np.flatnonzero(np.diff(np.r_[0, sw.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2]):
            if rng.random() < driver.sidewalk_pref:
                on_sw[a:b] = True
    lateral = np.interp(s_t, s, lat_s)
    on_sidewalk = np.interp(s_t, s, on_sw.astype(float)) > 0.5
    return DriveMotion(t, s_t, speed, accel, lateral, on_sidewalk)
