"""Routes: a polyline on the WGS-84 ellipsoid, measured by along-track distance.

Geodetic points are converted to a local East-North-Up plane at the route's first point
with pymap3d. Along-track distance ``s_m`` is measured on that plane; for routes of a few
tens of kilometres the difference from the geodesic length is far below a metre.
"""
from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple, Sequence

import numpy as np
import pymap3d

from .gnss import GnssSmootherConfig, smooth_gnss
from .io.recording import GnssTrack, Recording

__all__ = ["Route", "Segments", "Projection", "MAX_EXTENT_M"]

#: farthest a route may reach from its first point: along-track distances are measured on a
#: local East-North-Up plane, whose scale error grows as (distance / Earth radius)²
#: (2.5e-4 at 100 km)
MAX_EXTENT_M = 100e3


class Segments(NamedTuple):
    """N equal segments of a route."""

    edges_m: np.ndarray  #: shape (n + 1,), along-track distance of the edges, m
    midpoints_m: np.ndarray  #: shape (n,), along-track distance of the midpoints, m
    length_m: float  #: length of one segment, m


class Projection(NamedTuple):
    s_m: np.ndarray  #: along-track distance, m
    offset_m: np.ndarray  #: signed cross-track offset, m, positive to the left of travel


def _polyline_lengths(e, n):
    d = np.hypot(np.diff(e), np.diff(n))
    return d, np.concatenate([[0.0], np.cumsum(d)])


class Route:
    """A route as a polyline of geodetic points, measured along its length.

    Build one with :meth:`from_latlon` or :meth:`from_gnss`.

    Parameters
    ----------
    lat_deg, lon_deg : array_like, shape (n_points,)
        Vertices, degrees (WGS-84).
    height_m : array_like, shape (n_points,), optional
        Heights, m; zero when not given.
    name : str
        A name used in messages and saved models.
    """

    def __init__(self, lat_deg, lon_deg, height_m=None, *, name: str = "route"):
        lat = np.asarray(lat_deg, dtype=float).ravel()
        lon = np.asarray(lon_deg, dtype=float).ravel()
        h = np.zeros_like(lat) if height_m is None else np.asarray(height_m, dtype=float).ravel()
        if lat.shape != lon.shape or lat.shape != h.shape:
            raise ValueError(f"lat_deg, lon_deg and height_m must have one shape "
                             f"(got {lat.shape}, {lon.shape}, {h.shape})")
        if lat.size < 2:
            raise ValueError(f"a route needs at least 2 points (got {lat.size})")
        if not (np.all(np.isfinite(lat)) and np.all(np.isfinite(lon)) and np.all(np.isfinite(h))):
            raise ValueError("route points must be finite (found NaN or inf)")
        if np.any(np.abs(lat) > 90) or np.any(np.abs(lon) > 360):
            raise ValueError("latitudes must lie in [-90, 90] and longitudes in [-360, 360] degrees")
        self.origin_deg = (float(lat[0]), float(lon[0]), float(h[0]))
        e, n, u = pymap3d.geodetic2enu(lat, lon, h, *self.origin_deg)
        keep = np.concatenate([[True], np.hypot(np.diff(e), np.diff(n)) > 1e-6])
        self._e, self._n, self._u = e[keep], n[keep], u[keep]
        if self._e.size < 2:
            raise ValueError("route points all coincide; a route needs length")
        self.name = name
        self._seg_len, self._s = _polyline_lengths(self._e, self._n)
        if self._s[-1] < 1.0:
            raise ValueError(f"route {name!r} is {self._s[-1]:.3g} m long; a route needs at least 1 m")
        reach = float(np.max(np.hypot(self._e, self._n)))
        if reach > MAX_EXTENT_M:
            raise ValueError(f"route {name!r} reaches {reach / 1000:.0f} km from its first point; routes are "
                             f"measured on a local plane, valid to {MAX_EXTENT_M / 1000:.0f} km")
        self.lat_deg, self.lon_deg, self.height_m = lat[keep], lon[keep], h[keep]

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_latlon(cls, lat_deg, lon_deg, height_m=None, *, name: str = "route") -> "Route":
        """A route through the given points, in order."""
        return cls(lat_deg, lon_deg, height_m, name=name)

    @classmethod
    def from_gnss(cls, drives: Sequence[Recording | GnssTrack] | Recording | GnssTrack, *,
                  spacing_m: float = 5.0, max_accuracy_m: float = 30.0, n_iter: int = 2,
                  smoother: GnssSmootherConfig | None = None, name: str = "route") -> "Route":
        """A route from the GNSS tracks of one or more reference drives of it.

        Each drive's fixes are smoothed first (:func:`fusion.gnss.smooth_gnss`: a Kalman filter
        and RTS smoother that weighs each fix by its reported accuracy, uses the Doppler speed
        and course, and rejects multipath outliers), so that the fixes' zigzag does not add to
        the route's length. The first drive's smoothed track, where it moves, defines the
        route's extent, resampled every ``spacing_m``; it is taken at the smoother's states and
        every 0.25 s between them (:meth:`fusion.gnss.SmoothedGnss.at`: cubic Hermite with their
        velocities), so that a gap in the fixes (a tunnel, a street canyon) is bridged by the
        motion at its two ends, not by a chord. Simulated ``car-quick`` drive d004 lost its
        fixes for 14 s at a corner: the chord cut it by 37 m and made the route 26 m short;
        bridged, 9 m and 7 m (``car`` drives d010 / d013 / d014, the route's largest distance
        from the true one: 123 / 26 / 72 -> 62 / 13 / 36 m; the other drives' within 0.4 m of
        where they were). With several drives, every drive is then registered to the current
        route (projected along it, continuously) and the route becomes their average per
        ``spacing_m`` of distance, weighted by the smoother's variance; ``n_iter`` rounds of this.

        Parameters
        ----------
        drives : Recording, GnssTrack, or a list of them
        spacing_m : float
            Distance between the route's vertices, m.
        max_accuracy_m : float
            Fixes whose reported horizontal accuracy is worse are not used.
        n_iter : int
            Rounds of registration and averaging (several drives only).
        smoother : GnssSmootherConfig, optional
        """
        if isinstance(drives, (Recording, GnssTrack)):
            drives = [drives]
        tracks = [d.gnss if isinstance(d, Recording) else d for d in drives]
        if not tracks or any(t is None for t in tracks):
            raise ValueError("every reference drive needs a GNSS track")
        if not (np.isfinite(spacing_m) and spacing_m > 0):
            raise ValueError(f"spacing_m must be a positive number of metres (got {spacing_m!r})")
        cfg = replace(smoother or GnssSmootherConfig(), max_accuracy_m=float(max_accuracy_m))
        first = smooth_gnss(tracks[0], config=cfg)
        origin = first.origin_deg
        smoothed = [first] + [smooth_gnss(tr, origin_deg=origin, config=cfg) for tr in tracks[1:]]
        # where the vehicle stands, the fixes' slow error still drifts by metres: those
        # stretches would add their drift to the route's length
        td = np.union1d(np.arange(first.time_s[0], first.time_s[-1], 0.25), first.time_s)
        ed, nd = first.at(td)
        moving = np.interp(td, first.time_s, first.speed_mps) >= 1.0
        moving[[0, -1]] = True
        e, n = _thin(ed[moving], nd[moving], 1.0)
        if e.size < 2:
            raise ValueError("the reference drive does not move: a route needs length"
                             + (f" ({tracks[0].source})" if tracks[0].source else ""))
        route = cls._from_enu(*_resample(e, n, spacing_m), origin, name)
        for _ in range(n_iter if len(smoothed) > 1 else 0):
            n_bins = max(2, int(np.ceil(route.length_m / spacing_m)) + 1)
            s_grid = np.linspace(0.0, route.length_m, n_bins)
            sum_e, sum_n, sum_w = np.zeros(n_bins), np.zeros(n_bins), np.zeros(n_bins)
            for sm in smoothed:
                # densely along the smoothed track (Hermite between its states), so that the
                # stretch of an outer lane that projects onto a corner's vertex is short and
                # bridging it does not cut the corner
                td = np.arange(sm.time_s[0], sm.time_s[-1], 0.25)
                ed, nd = sm.at(td)
                wd = 1.0 / np.interp(td, sm.time_s, sm.pos_sd_m) ** 2
                s = route._project_enu(ed, nd, continuous=True, reach_m=15.0).s_m
                s = np.maximum.accumulate(s)   # registered: forward along the route only
                keep = np.concatenate([[True], np.diff(s) > 1e-3])
                sd_, ed, nd, wd = s[keep], ed[keep], nd[keep], wd[keep]
                if sd_.size < 2:
                    continue
                inside = (s_grid >= sd_[0]) & (s_grid <= sd_[-1])
                w = np.interp(s_grid[inside], sd_, wd)
                sum_e[inside] += w * np.interp(s_grid[inside], sd_, ed)
                sum_n[inside] += w * np.interp(s_grid[inside], sd_, nd)
                sum_w[inside] += w
            ok = sum_w > 0
            e, n = _thin(sum_e[ok] / sum_w[ok], sum_n[ok] / sum_w[ok], 0.5)
            route = cls._from_enu(*_resample(e, n, spacing_m), origin, name)
        return route

    @classmethod
    def _from_enu(cls, e, n, origin_deg, name) -> "Route":
        lat, lon, _ = pymap3d.enu2geodetic(e, n, origin_deg[2], *origin_deg)
        return cls(lat, lon, np.full(np.size(e), origin_deg[2]), name=name)

    # ----------------------------------------------------------------- geometry
    @property
    def length_m(self) -> float:
        """Length of the route along the polyline, m."""
        return float(self._s[-1])

    def enu(self) -> tuple[np.ndarray, np.ndarray]:
        """Vertices as (east_m, north_m) in the route's local ENU plane."""
        return self._e.copy(), self._n.copy()

    def to_enu(self, lat_deg, lon_deg) -> tuple[np.ndarray, np.ndarray]:
        """Geodetic points to the route's local ENU plane, m."""
        e, n, _ = pymap3d.geodetic2enu(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                       self.origin_deg[2], *self.origin_deg)
        return np.asarray(e), np.asarray(n)

    def at(self, s_m) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude (degrees) of the point at along-track distance ``s_m``."""
        e, n = self.enu_at(s_m)
        u = np.interp(np.clip(s_m, 0, self.length_m), self._s, self._u)
        lat, lon, _ = pymap3d.enu2geodetic(e, n, u, *self.origin_deg)
        return np.asarray(lat)[()], np.asarray(lon)[()]

    def enu_at(self, s_m) -> tuple[np.ndarray, np.ndarray]:
        """(east_m, north_m) at along-track distance ``s_m`` (clipped to the route)."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        return np.interp(s, self._s, self._e), np.interp(s, self._s, self._n)

    def polyline_between(self, s0_m: float, s1_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Latitude and longitude (degrees) of the route from ``s0_m`` to ``s1_m``: the two
        end points and every vertex between them."""
        a, b = sorted((float(np.clip(s0_m, 0, self.length_m)), float(np.clip(s1_m, 0, self.length_m))))
        inner = self._s[(self._s > a) & (self._s < b)]
        s = np.concatenate([[a], inner, [b]])
        lat, lon = self.at(s)
        return np.atleast_1d(lat), np.atleast_1d(lon)

    def heading_at(self, s_m) -> np.ndarray:
        """Direction of travel at ``s_m``, radians clockwise from north."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        i = np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, self._seg_len.size - 1)
        return np.arctan2(np.diff(self._e)[i], np.diff(self._n)[i])

    def project(self, lat_deg, lon_deg, *, continuous: bool = False,
                max_speed_mps: float = 60.0, dt_s: float = 1.0) -> Projection:
        """Along-track distance and signed cross-track offset of geodetic points.

        Parameters
        ----------
        lat_deg, lon_deg : array_like, shape (n,)
            Points, degrees.
        continuous : bool
            Treat the points as a drive in time order: each point is matched only to the
            part of the route within reach of the previous match (``max_speed_mps * dt_s``
            ahead, a little behind), so a route that passes near itself does not make the
            projection jump to the other pass. The first point takes the nearest piece.
        max_speed_mps, dt_s : float
            Reach per step for ``continuous``.

        Returns
        -------
        Projection
            ``s_m`` in [0, length_m] and ``offset_m``, positive to the left of travel.
        """
        e, n = self.to_enu(lat_deg, lon_deg)
        return self._project_enu(np.atleast_1d(e), np.atleast_1d(n), continuous=continuous,
                                 reach_m=max_speed_mps * dt_s)

    def _project_enu(self, e, n, *, continuous=False, reach_m=60.0) -> Projection:
        e = np.asarray(e, float)
        n = np.asarray(n, float)
        if not continuous:
            ax, ay = self._e[:-1], self._n[:-1]
            dx, dy = np.diff(self._e), np.diff(self._n)
            L2 = dx * dx + dy * dy
            s = np.empty(e.shape)
            off = np.empty(e.shape)
            for lo in range(0, e.size, 2048):  # chunks bound the memory of the distance table
                sl = slice(lo, lo + 2048)
                px, py = e[sl, None] - ax, n[sl, None] - ay
                t = np.clip((px * dx + py * dy) / L2, 0.0, 1.0)
                qx, qy = px - t * dx, py - t * dy
                d2 = qx * qx + qy * qy
                k = np.argmin(d2, axis=1)
                rows = np.arange(k.size)
                s[sl] = self._s[k] + t[rows, k] * self._seg_len[k]
                cross = dx[k] * py[rows, k] - dy[k] * px[rows, k]
                off[sl] = np.sign(cross) * np.sqrt(d2[rows, k])
            return Projection(s, off)
        # A drive may start where the route passes twice (a loop ends near its start). Track
        # from every distinct place the first point could be on, keep the best-fitting track.
        first = self._project_all(e[:1], n[:1])
        d_first = np.sqrt(first[1])
        near = np.flatnonzero(d_first <= d_first.min() + 30.0)
        starts = []
        for k in near[np.argsort(d_first[near])]:
            s0 = first[0][k]
            if all(abs(s0 - t) > 50.0 for t in starts):
                starts.append(s0)
        best = None
        for s0 in starts[:4]:
            proj = self._track(e, n, s0, reach_m)
            cost = float(np.sum(np.minimum(np.abs(proj.offset_m), 200.0)))
            if best is None or cost < best[0]:
                best = (cost, proj)
        return best[1]

    def _project_all(self, e, n):
        """For each point and each polyline piece: (s of the foot point, squared distance)."""
        ax, ay = self._e[:-1], self._n[:-1]
        dx, dy = np.diff(self._e), np.diff(self._n)
        px, py = e[:, None] - ax, n[:, None] - ay
        t = np.clip((px * dx + py * dy) / (dx * dx + dy * dy), 0.0, 1.0)
        qx, qy = px - t * dx, py - t * dy
        return (self._s[:-1] + t * self._seg_len)[0], (qx * qx + qy * qy)[0]

    def _track(self, e, n, s_start, reach_m) -> Projection:
        ax, ay = self._e[:-1], self._n[:-1]
        dx, dy = np.diff(self._e), np.diff(self._n)
        L2 = dx * dx + dy * dy
        s = np.empty(e.shape)
        off = np.empty(e.shape)
        s_prev = float(s_start)
        for i in range(e.size):
            lo_s = s_prev - 0.25 * reach_m - 20.0 if i else s_prev - 1.0
            hi_s = s_prev + reach_m + 20.0 if i else s_prev + 1.0
            cand = np.flatnonzero((self._s[1:] >= lo_s) & (self._s[:-1] <= hi_s))
            px, py = e[i] - ax[cand], n[i] - ay[cand]
            t = np.clip((px * dx[cand] + py * dy[cand]) / L2[cand], 0.0, 1.0)
            qx, qy = px - t * dx[cand], py - t * dy[cand]
            d2 = qx * qx + qy * qy
            j = int(np.argmin(d2))
            k = cand[j]
            s[i] = min(max(self._s[k] + t[j] * self._seg_len[k], lo_s), hi_s)
            cross = dx[k] * py[j] - dy[k] * px[j]
            off[i] = np.sign(cross) * np.sqrt(d2[j])
            s_prev = s[i]
        return Projection(s, off)

    # ----------------------------------------------------------------- segments
    def segments(self, n: int) -> Segments:
        """The route cut into ``n`` equal segments."""
        n = _check_n(n)
        edges = np.linspace(0.0, self.length_m, n + 1)
        return Segments(edges, 0.5 * (edges[:-1] + edges[1:]), self.length_m / n)

    def segment_of(self, s_m, n: int) -> np.ndarray:
        """Index (0 to n - 1) of the segment holding along-track distance ``s_m``."""
        n = _check_n(n)
        s = np.asarray(s_m, dtype=float)
        return np.clip(np.floor(s / self.length_m * n), 0, n - 1).astype(int)

    # ----------------------------------------------------------------- labels
    def distance_along(self, gnss: GnssTrack | Recording, time_s, *, monotone: bool = True,
                       max_accuracy_m: float = 50.0) -> np.ndarray:
        """Along-track distance at ``time_s``, interpolated between GNSS fixes, m.

        The fixes are smoothed (:func:`fusion.gnss.smooth_gnss`), then projected continuously (see :meth:`project`). With ``monotone`` the
        projected distances are fitted by isotonic regression, since a vehicle on the route
        does not drive backwards; this removes GNSS jitter while standing.
        Times outside the fixes take the first or last value.
        """
        track = gnss.gnss if isinstance(gnss, Recording) else gnss
        if track is None:
            raise ValueError("distance_along needs a GNSS track (the recording has none)")
        ok = track.valid() & ~(track.h_accuracy_m > max_accuracy_m)
        if ok.sum() < 2:
            raise ValueError(f"the GNSS track has {int(ok.sum())} usable fixes; at least 2 are "
                             f"needed" + (f" in {track.source}" if track.source else ""))
        if self.travel_direction(track, max_accuracy_m=max_accuracy_m) < -0.5:
            raise ValueError(
                f"{track.source or 'the GNSS track'} runs backwards along the route {self.name!r}: "
                f"distances along it would be wrong. Use route.reversed() for drives the other way")
        sm = smooth_gnss(track, origin_deg=self.origin_deg,
                         config=GnssSmootherConfig(max_accuracy_m=float(max_accuracy_m)))
        # the smoothed track on a uniform 1 s clock (Hermite across GNSS gaps), so that the
        # continuous projection's reach per step holds whatever the gaps between fixes
        t = np.unique(np.concatenate([np.arange(sm.time_s[0], sm.time_s[-1], 1.0), sm.time_s[[-1]]]))
        e, n = sm.at(t)
        s = self._project_enu(e, n, continuous=True, reach_m=60.0).s_m
        if monotone:
            from sklearn.isotonic import IsotonicRegression

            # weighted by the fixes' reported accuracy (a phone reports a worse accuracy during
            # most multipath excursions, which then pull the fit less) and, inside gaps, by the
            # smoother's own growing uncertainty
            sd = np.maximum(np.interp(t, sm.time_s, sm.fix_sd_m), np.interp(t, sm.time_s, sm.pos_sd_m))
            s = IsotonicRegression(increasing=True).fit_transform(t, s, sample_weight=1.0 / sd ** 2)
        return np.interp(np.asarray(time_s, float), t, s)

    def travel_direction(self, gnss: GnssTrack | Recording, *, max_accuracy_m: float = 50.0) -> float:
        """How a GNSS track runs along the route: +1 all forward, -1 all backward.

        The weighted share of forward steps between consecutive fixes projected freely on
        the route (steps of 1-100 m only: standing jitter and jumps between the ends of a
        loop do not count). 0 when the track does not move along the route.
        """
        track = gnss.gnss if isinstance(gnss, Recording) else gnss
        ok = track.valid() & ~(track.h_accuracy_m > max_accuracy_m)
        if ok.sum() < 2:
            return 0.0
        d = np.diff(self.project(track.lat_deg[ok], track.lon_deg[ok]).s_m)
        d = d[(np.abs(d) >= 1.0) & (np.abs(d) <= 100.0)]
        tot = np.abs(d).sum()
        return float(d.sum() / tot) if tot > 0 else 0.0

    def reversed(self) -> "Route":
        """The same road driven the other way."""
        return Route(self.lat_deg[::-1], self.lon_deg[::-1], self.height_m[::-1], name=f"{self.name} (reversed)")

    def labels(self, gnss: GnssTrack | Recording, time_s, n: int, **kw) -> tuple[np.ndarray, np.ndarray]:
        """(along-track distance in m, segment index) at ``time_s``: training labels."""
        s = self.distance_along(gnss, time_s, **kw)
        return s, self.segment_of(s, n)

    def __repr__(self) -> str:
        return f"Route({self.name!r}, {self.length_m:.1f} m, {self._e.size} points)"

    # ----------------------------------------------------------------- file I/O
    @classmethod
    def from_file(cls, path, *, name: str | None = None) -> "Route":
        """A route from a CSV of latitude, longitude points or a GeoJSON LineString."""
        from .io.routefile import read_route_points

        lat, lon = read_route_points(path)
        return cls(lat, lon, name=name or str(path))


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"the number of segments must be a positive integer (got {n!r})")
    return int(n)


def _thin(e, n, min_step_m: float):
    """Drop points closer than ``min_step_m`` to the last one kept (standing still)."""
    keep = [0]
    for i in range(1, np.size(e)):
        if np.hypot(e[i] - e[keep[-1]], n[i] - n[keep[-1]]) >= min_step_m:
            keep.append(i)
    keep = np.asarray(keep)
    return np.asarray(e)[keep], np.asarray(n)[keep]


def _resample(e, n, spacing_m: float):
    """A polyline resampled every ``spacing_m`` of its length (its end point kept)."""
    _, s = _polyline_lengths(e, n)
    k = max(2, int(np.ceil(s[-1] / spacing_m)) + 1)
    g = np.linspace(0.0, s[-1], k)
    return np.interp(g, s, e), np.interp(g, s, n)
