"""Routes: a polyline on the WGS-84 ellipsoid, measured by along-track distance.

Geodetic points are converted to a local East-North-Up plane at the route's first point
with pymap3d. Along-track distance ``s_m`` is measured on that plane; for routes of a few
tens of kilometres the difference from the geodesic length is far below a metre.
"""
from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
import pymap3d

from .io.recording import GnssTrack, Recording

__all__ = ["Route", "Segments", "Projection"]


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
        self.lat_deg, self.lon_deg, self.height_m = lat[keep], lon[keep], h[keep]

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_latlon(cls, lat_deg, lon_deg, height_m=None, *, name: str = "route") -> "Route":
        """A route through the given points, in order."""
        return cls(lat_deg, lon_deg, height_m, name=name)

    @classmethod
    def from_gnss(cls, drives: Sequence[Recording | GnssTrack] | Recording | GnssTrack, *,
                  spacing_m: float = 5.0, max_accuracy_m: float = 30.0,
                  name: str = "route") -> "Route":
        """A route from the GNSS tracks of one or more reference drives of it.

        The first drive defines the shape: its valid fixes (finite, accuracy within
        ``max_accuracy_m``, not standing still) are resampled every ``spacing_m``. Later
        drives are projected onto it and their positions averaged per ``spacing_m`` bin, which
        shrinks GNSS noise by about the square root of the number of drives.
        """
        if isinstance(drives, (Recording, GnssTrack)):
            drives = [drives]
        tracks = [d.gnss if isinstance(d, Recording) else d for d in drives]
        if not tracks or any(t is None for t in tracks):
            raise ValueError("every reference drive needs a GNSS track")
        ref = tracks[0]
        lat, lon, h = _clean_fixes(ref, max_accuracy_m)
        base = cls(lat, lon, h, name=name)
        n_bins = max(2, int(np.ceil(base.length_m / spacing_m)) + 1)
        s_grid = np.linspace(0.0, base.length_m, n_bins)
        e0, n0 = np.interp(s_grid, base._s, base._e), np.interp(s_grid, base._s, base._n)
        u0 = np.interp(s_grid, base._s, base._u)
        sum_e, sum_n, count = e0.copy(), n0.copy(), np.ones(n_bins)
        for tr in tracks[1:]:
            la, lo, hh = _clean_fixes(tr, max_accuracy_m)
            e, n, _ = pymap3d.geodetic2enu(la, lo, hh, *base.origin_deg)
            proj = base._project_enu(e, n, continuous=True)
            # Each later drive, resampled on the reference's distance grid, votes at every
            # grid point it covers.
            order = np.argsort(proj.s_m, kind="stable")
            sd, ed, nd = proj.s_m[order], e[order], n[order]
            keep = np.concatenate([[True], np.diff(sd) > 1e-6])
            sd, ed, nd = sd[keep], ed[keep], nd[keep]
            if sd.size < 2:
                continue
            inside = (s_grid >= sd[0]) & (s_grid <= sd[-1])
            sum_e[inside] += np.interp(s_grid[inside], sd, ed)
            sum_n[inside] += np.interp(s_grid[inside], sd, nd)
            count[inside] += 1.0
        e_avg, n_avg = sum_e / count, sum_n / count
        la, lo, hh = pymap3d.enu2geodetic(e_avg, n_avg, u0, *base.origin_deg)
        return cls(la, lo, hh, name=name)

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

        The fixes are projected continuously (see :meth:`project`). With ``monotone`` the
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
        t = track.time_s[ok]
        dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
        s = self.project(track.lat_deg[ok], track.lon_deg[ok], continuous=True, dt_s=max(dt, 1.0)).s_m
        if monotone:
            from sklearn.isotonic import IsotonicRegression

            s = IsotonicRegression(increasing=True).fit_transform(t, s)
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


def _clean_fixes(track: GnssTrack, max_accuracy_m: float):
    ok = track.valid() & ~(track.h_accuracy_m > max_accuracy_m)
    if ok.sum() < 2:
        raise ValueError(f"a GNSS track has {int(ok.sum())} usable fixes; at least 2 are needed"
                         + (f" ({track.source})" if track.source else ""))
    lat, lon = track.lat_deg[ok], track.lon_deg[ok]
    h = np.where(np.isfinite(track.height_m[ok]), track.height_m[ok], 0.0)
    # Drop fixes that have not moved 1 m from the last kept one (standing at lights).
    e, n, _ = pymap3d.geodetic2enu(lat, lon, h, lat[0], lon[0], h[0])
    keep = [0]
    for i in range(1, e.size):
        if np.hypot(e[i] - e[keep[-1]], n[i] - n[keep[-1]]) >= 1.0:
            keep.append(i)
    keep = np.asarray(keep)
    return lat[keep], lon[keep], h[keep]
