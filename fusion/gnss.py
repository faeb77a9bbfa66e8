"""A phone's GNSS fixes smoothed into a track: the basis of routes and training labels.

A phone reports about one fix a second, each a few metres off, with now and then a fix
thrown tens of metres by a reflection, and nothing at all in tunnels. Joining the raw fixes
into a polyline adds their zigzag to its length (+11 % on a simulated 5.9 km route) and
makes every label drawn from it wrong by the same amount. This module runs a
constant-velocity Kalman filter over the fixes and a Rauch-Tung-Striebel smoother back over
the filtered states (filterpy's ``predict``, ``update`` and ``rts_smoother``):

- state ``[east, north, v_east, v_north]`` in a local ENU plane (m, m/s), with white
  acceleration noise of ``accel_sd_mps2`` (Bar-Shalom, Li and Kirubarajan, *Estimation
  with Applications to Tracking and Navigation*, 2001, §6.3.2: the discretised continuous
  white-noise acceleration model);
- each fix measures the position with a standard deviation per axis of the phone's own
  horizontal accuracy divided by 1.51 (iOS and Android report the radius of a 68 %
  circle; for a circular Gaussian that radius is 1.51 sigma), floored at ``min_sd_m``;
- where the phone reports a ground speed and a course (Doppler, far better than the
  position's differences), they measure the velocity; a reported speed below 0.5 m/s
  measures a standstill. Phones do report stale or placeholder values (a course of 0, a
  speed while standing), so the smoother first runs on the positions alone and then again
  with only the velocities that pass the same gate against that first pass;
- a fix whose innovation lies outside the 99.9 % gate of a chi-square with two degrees of
  freedom is an outlier and is not used (its index is reported).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pymap3d
from filterpy.kalman import predict, rts_smoother, update

from .io.recording import GnssTrack

__all__ = ["GnssSmootherConfig", "SmoothedGnss", "smooth_gnss", "ACCURACY_TO_SD", "time_to_nearest_fix"]

#: a 68 % circle of radius r holds a circular Gaussian of sigma r / 1.51 per axis
ACCURACY_TO_SD = 1.0 / 1.5096
_CHI2_2DOF_999 = 13.8155  # 99.9 % quantile of chi-square with 2 degrees of freedom


@dataclass(frozen=True)
class GnssSmootherConfig:
    """Settings of :func:`smooth_gnss`.

    Parameters
    ----------
    accel_sd_mps2 : float
        Spectral density (as an acceleration sd over one second) of the vehicle's
        manoeuvres, m/s².
    min_sd_m, default_sd_m : float
        Floor on the position sd of a fix, and the sd used where the phone reports no
        accuracy, m.
    speed_sd_mps, course_sd_deg : float
        Sd of the phone's Doppler speed and of its course over ground.
    max_accuracy_m : float
        Fixes whose reported accuracy is worse are not used.
    gate : float
        Chi-square (2 dof) gate on the position innovation; larger accepts more.
    """

    accel_sd_mps2: float = 1.5
    min_sd_m: float = 1.0
    default_sd_m: float = 5.0
    speed_sd_mps: float = 0.5
    course_sd_deg: float = 5.0
    max_accuracy_m: float = 50.0
    gate: float = _CHI2_2DOF_999

    def __post_init__(self):
        for name in ("accel_sd_mps2", "min_sd_m", "default_sd_m", "speed_sd_mps", "course_sd_deg",
                     "max_accuracy_m", "gate"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"GnssSmootherConfig.{name} must be a positive number (got {v!r})")


#: the most a Hermite tangent between two smoothed states may be, in chords between them
#: (:meth:`SmoothedGnss.at`): a quarter circle's arc is 1.11 chords, so the curve round a corner
#: driven without fixes keeps its velocities' tangents
HERMITE_TANGENT_CAP = 1.5


class SmoothedGnss(NamedTuple):
    """A smoothed GNSS track in a local ENU plane (``origin_deg``)."""

    time_s: np.ndarray       #: shape (n,), times of the fixes used, s
    east_m: np.ndarray       #: shape (n,), smoothed position, m
    north_m: np.ndarray      #: shape (n,)
    vel_e_mps: np.ndarray    #: shape (n,), smoothed velocity, m/s
    vel_n_mps: np.ndarray    #: shape (n,)
    pos_sd_m: np.ndarray     #: shape (n,), sd of the smoothed position per axis (rms of e, n), m
    fix_sd_m: np.ndarray     #: shape (n,), the sd per axis each fix was given (from its reported accuracy), m
    origin_deg: tuple        #: (lat, lon, height) of the ENU plane's origin
    rejected: np.ndarray     #: indices (into the track's fixes) rejected as outliers

    @property
    def speed_mps(self) -> np.ndarray:
        return np.hypot(self.vel_e_mps, self.vel_n_mps)

    def latlon(self) -> tuple[np.ndarray, np.ndarray]:
        """The smoothed positions as geodetic latitude and longitude, degrees."""
        lat, lon, _ = pymap3d.enu2geodetic(self.east_m, self.north_m, 0.0, *self.origin_deg)
        return np.asarray(lat), np.asarray(lon)

    def at(self, time_s) -> tuple[np.ndarray, np.ndarray]:
        """Position (east_m, north_m) at arbitrary times: cubic Hermite between the smoothed
        states (position and velocity), clamped to the first and last state outside.

        Each end's tangent is its velocity times the interval, but at most
        :data:`HERMITE_TANGENT_CAP` times the chord between the two states: across a gap in
        the fixes in which the vehicle stood (a queue in a tunnel), the speeds at its ends
        say nothing of the distance covered, and uncapped tangents bulged the curve far off
        the road (a 170 s gap with 150 s of it standing at the corner of an L, 12 m/s either
        side: 274 m; capped, 29 m, ``tests/test_gnss.py``)."""
        t = np.clip(np.asarray(time_s, float), self.time_s[0], self.time_s[-1])
        if self.time_s.size < 2:
            return np.full(t.shape, self.east_m[0]), np.full(t.shape, self.north_m[0])
        i = np.clip(np.searchsorted(self.time_s, t, side="right") - 1, 0, self.time_s.size - 2)
        h = self.time_s[i + 1] - self.time_s[i]
        u = (t - self.time_s[i]) / h
        h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u
        h01, h11 = -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2
        chord = np.hypot(self.east_m[i + 1] - self.east_m[i], self.north_m[i + 1] - self.north_m[i])
        speed = self.speed_mps
        cap = HERMITE_TANGENT_CAP * chord

        def span(j):       # the tangent's time scale at state j: the interval, capped
            return np.minimum(h, cap / np.maximum(speed[j], 1e-9))

        s0, s1 = span(i), span(i + 1)
        out = []
        for p, v in ((self.east_m, self.vel_e_mps), (self.north_m, self.vel_n_mps)):
            out.append(h00 * p[i] + h10 * s0 * v[i] + h01 * p[i + 1] + h11 * s1 * v[i + 1])
        return out[0], out[1]


def _usable(track: GnssTrack, cfg: GnssSmootherConfig) -> np.ndarray:
    acc = track.h_accuracy_m
    ok = track.valid() & ~(acc > cfg.max_accuracy_m) & ~(acc <= 0)
    return ok & (np.abs(track.lat_deg) <= 90) & (np.abs(track.lon_deg) <= 360)


def smooth_gnss(track: GnssTrack, *, origin_deg: tuple | None = None,
                config: GnssSmootherConfig | None = None) -> SmoothedGnss:
    """Smooth a phone's GNSS track (see the module docstring for the model).

    Parameters
    ----------
    track : GnssTrack
    origin_deg : (lat, lon, height), optional
        Origin of the local ENU plane; the first usable fix when not given.
    config : GnssSmootherConfig, optional

    Returns
    -------
    SmoothedGnss
        One state per usable fix (finite position, accuracy within ``max_accuracy_m``),
        outliers included (their position did not enter; the smoother bridges them).

    Raises
    ------
    ValueError
        When fewer than two fixes are usable.
    """
    cfg = config or GnssSmootherConfig()
    ok = _usable(track, cfg)
    where = f" in {track.source}" if track.source else ""
    if ok.sum() < 2:
        raise ValueError(f"the GNSS track has {int(ok.sum())} usable fixes{where}; at least 2 are needed")
    idx = np.flatnonzero(ok)
    t = track.time_s[idx]
    lat, lon = track.lat_deg[idx], track.lon_deg[idx]
    if origin_deg is None:
        origin_deg = (float(lat[0]), float(lon[0]), 0.0)
    e, n, _ = pymap3d.geodetic2enu(lat, lon, 0.0, *origin_deg)
    e, n = np.asarray(e, float), np.asarray(n, float)
    acc = track.h_accuracy_m[idx]
    sd = np.where(np.isfinite(acc), acc * ACCURACY_TO_SD, cfg.default_sd_m)
    sd = np.maximum(sd, cfg.min_sd_m)
    vel_z, vel_R = _doppler_velocity(track.speed_mps[idx], np.radians(track.heading_deg[idx]), cfg)
    # pass 1 on the positions alone; pass 2 adds the Doppler velocities that agree with it
    # (a phone may report a course of 0 or a stale speed: those are not used)
    xs, ps, rejected = _smooth(t, e, n, sd, None, None, cfg)
    if np.isfinite(vel_z[:, 0]).any():
        use = np.zeros(t.size, bool)
        for k in np.flatnonzero(np.isfinite(vel_z[:, 0])):
            y = vel_z[k] - xs[k, 2:]
            S = ps[k, 2:, 2:] + vel_R[k]
            use[k] = float(y @ np.linalg.solve(S, y)) <= cfg.gate
        if use.any():
            vz = np.where(use[:, None], vel_z, np.nan)
            xs, ps, rejected = _smooth(t, e, n, sd, vz, vel_R, cfg)
    pos_sd = np.sqrt(0.5 * (ps[:, 0, 0] + ps[:, 1, 1]))
    return SmoothedGnss(t, xs[:, 0], xs[:, 1], xs[:, 2], xs[:, 3], pos_sd, sd, tuple(origin_deg),
                        idx[np.asarray(rejected, int)])


def _doppler_velocity(spd, crs, cfg: GnssSmootherConfig):
    """Velocity measurements (ENU, m/s) and their covariances from a reported speed and
    course; NaN where there is none. A speed below 0.5 m/s measures a standstill."""
    m = spd.size
    z = np.full((m, 2), np.nan)
    R = np.tile(np.eye(2) * cfg.speed_sd_mps ** 2, (m, 1, 1))
    sig_c = np.radians(cfg.course_sd_deg)
    for k in range(m):
        if not (np.isfinite(spd[k]) and spd[k] >= 0):
            continue
        if spd[k] < 0.5:
            z[k] = 0.0
        elif np.isfinite(crs[k]):
            u = np.array([np.sin(crs[k]), np.cos(crs[k])])      # along track, ENU
            w = np.array([u[1], -u[0]])                          # across
            z[k] = spd[k] * u
            R[k] = (cfg.speed_sd_mps ** 2 * np.outer(u, u) + (spd[k] * sig_c) ** 2 * np.outer(w, w)
                    + 1e-6 * np.eye(2))
    return z, R


def _smooth(t, e, n, sd, vel_z, vel_R, cfg: GnssSmootherConfig):
    """Forward filter with gated positions (and velocities where given), then RTS."""
    m = t.size
    Xs, Ps, Fs, Qs = np.empty((m, 4)), np.empty((m, 4, 4)), np.empty((m, 4, 4)), np.empty((m, 4, 4))
    H_pos = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    H_vel = np.array([[0, 0, 1.0, 0], [0, 0, 0, 1.0]])
    q = cfg.accel_sd_mps2 ** 2
    x = np.array([e[0], n[0], 0.0, 0.0])
    P = np.diag([sd[0] ** 2, sd[0] ** 2, 50.0 ** 2, 50.0 ** 2])   # a diffuse velocity
    rejected = []
    for k in range(m):
        if k:
            F, Q = _cv_model(float(t[k] - t[k - 1]), q)
            Fs[k - 1], Qs[k - 1] = F, Q
            x, P = predict(x, P, F, Q)
        if vel_z is not None and np.isfinite(vel_z[k, 0]):
            x, P = update(x, P, vel_z[k], vel_R[k], H_vel)
        z = np.array([e[k], n[k]])
        R = np.eye(2) * sd[k] ** 2
        y = z - H_pos @ x
        S = H_pos @ P @ H_pos.T + R
        if k == 0 or float(y @ np.linalg.solve(S, y)) <= cfg.gate:
            x, P = update(x, P, z, R, H_pos)
        else:
            rejected.append(k)
        Xs[k], Ps[k] = x, P
    Fs[m - 1], Qs[m - 1] = np.eye(4), np.zeros((4, 4))
    xs, ps, _, _ = rts_smoother(Xs, Ps, Fs, Qs)
    return xs, ps, rejected


def _cv_model(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity transition and its discretised white-acceleration noise (2-D)."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    a, b, c = dt ** 3 / 3.0, dt ** 2 / 2.0, dt
    Q = q * np.array([[a, 0, b, 0], [0, a, 0, b], [b, 0, c, 0], [0, b, 0, c]])
    return F, Q


def time_to_nearest_fix(fix_time_s, time_s) -> np.ndarray:
    """How far each of ``time_s`` lies from the nearest of the (increasing) fix times, s;
    inf where there is no fix."""
    tf = np.asarray(fix_time_s, float)
    t = np.asarray(time_s, float)
    if tf.size == 0:
        return np.full(t.shape, np.inf)
    i = np.searchsorted(tf, t)
    after = tf[np.clip(i, 0, tf.size - 1)]
    before = tf[np.clip(i - 1, 0, tf.size - 1)]
    return np.minimum(np.abs(t - after), np.abs(t - before))
