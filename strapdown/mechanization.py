"""Strapdown mechanization in the local-level ENU frame, on the WGS-84 ellipsoid.

State: geodetic position (lat, lon, h), ENU velocity ``vel_n`` and attitude ``quat_nb``.
Between two samples the angular rate and specific force are taken as linear in time;
the attitude and velocity increments then carry the usual second-order coning and
sculling terms and the rotation of the velocity increment within the interval. The ENU
frame's own rotation (Earth rate plus transport rate), Coriolis and normal gravity are
applied at the interval's midpoint, extrapolated from the previous step. Position follows
the trapezoid rule on the geodetic rates.

The loop is compiled by numba; it runs at millions of samples per second.
"""
from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from scipy.spatial.transform import Rotation

from . import earth
from .rotations import quat_from_rotation, rotation_from_quat, rpy_from_rotation

__all__ = ["Trajectory", "mechanize"]


class Trajectory(NamedTuple):
    """A navigation solution, one row per IMU sample."""

    time_s: np.ndarray   #: shape (n,), s
    lat_rad: np.ndarray  #: shape (n,), geodetic latitude, rad
    lon_rad: np.ndarray  #: shape (n,), longitude, rad
    h_m: np.ndarray      #: shape (n,), ellipsoidal height, m
    vel_n: np.ndarray    #: shape (n, 3), ENU velocity, m/s
    quat_nb: np.ndarray  #: shape (n, 4), scalar-first quaternion body -> ENU

    def rotation(self) -> Rotation:
        """Attitude as a scipy rotation ``b -> n``."""
        return rotation_from_quat(self.quat_nb)

    def rpy(self) -> np.ndarray:
        """Roll, pitch, yaw, rad, shape (n, 3) (yaw counter-clockwise from east)."""
        return rpy_from_rotation(self.rotation())

    def enu(self, lat0_rad: float, lon0_rad: float, h0_m: float = 0.0) -> np.ndarray:
        """Positions in the ENU plane at the given origin, m, shape (n, 3)."""
        import pymap3d

        e, n, u = pymap3d.geodetic2enu(self.lat_rad, self.lon_rad, self.h_m, lat0_rad, lon0_rad,
                                       h0_m, deg=False)
        return np.column_stack([e, n, u])


@numba.njit(cache=True)
def _qmul(a, b):
    return np.array([
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ])


@numba.njit(cache=True)
def _qexp(v):
    """Quaternion of the rotation vector v (rad)."""
    a = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if a < 1e-8:
        s = 0.5 - a * a / 48.0
        c = 1.0 - a * a / 8.0
    else:
        s = np.sin(0.5 * a) / a
        c = np.cos(0.5 * a)
    return np.array([c, s * v[0], s * v[1], s * v[2]])


@numba.njit(cache=True)
def _qrot(q, v):
    """Rotate vector v by unit quaternion q (q v q*)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    return np.array([v[0] + w * tx + y * tz - z * ty,
                     v[1] + w * ty + z * tx - x * tz,
                     v[2] + w * tz + x * ty - y * tx])


@numba.njit(cache=True)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@numba.njit(cache=True)
def _gravity(lat, h):
    s2 = np.sin(lat) ** 2
    g0 = earth.GAMMA_E * (1.0 + earth._K * s2) / np.sqrt(1.0 - earth.E2 * s2)
    return g0 * (1.0 - 2.0 / earth.A * (1.0 + earth.F + earth._M - 2.0 * earth.F * s2) * h
                 + 3.0 / earth.A ** 2 * h * h)


@numba.njit(cache=True)
def _radii(lat, h):
    s2 = np.sin(lat) ** 2
    w = np.sqrt(1.0 - earth.E2 * s2)
    return earth.A * (1.0 - earth.E2) / (w * w * w) + h, earth.A / w + h


@numba.njit(cache=True)
def _omega_in(lat, h, v, rotate_earth):
    rn, re = _radii(lat, h)
    om = earth.OMEGA_IE if rotate_earth else 0.0
    wie = np.array([0.0, om * np.cos(lat), om * np.sin(lat)])
    wen = np.array([-v[1] / rn, v[0] / re, v[0] * np.tan(lat) / re])
    return wie, wen


@numba.njit(cache=True)
def _integrate(t, gyro, accel, lat, lon, h, vel, quat, rotate_earth, with_height):
    n = t.size
    v_prev = vel[0].copy()
    for k in range(n - 1):
        dt = t[k + 1] - t[k]
        w0, w1 = gyro[k], gyro[k + 1]
        f0, f1 = accel[k], accel[k + 1]
        th_lin = 0.5 * (w0 + w1) * dt
        dv_lin = 0.5 * (f0 + f1) * dt
        theta = th_lin + _cross(w0, w1) * (dt * dt / 12.0)
        dv_b = dv_lin + (_cross(w0, f1) + _cross(f0, w1)) * (dt * dt / 12.0) \
            + 0.5 * _cross(th_lin, dv_lin)
        # midpoint estimates of position and velocity for the frame-rate terms
        v_mid = vel[k] + 0.5 * (vel[k] - v_prev)
        rn, re = _radii(lat[k], h[k])
        lat_mid = lat[k] + 0.5 * v_mid[1] / rn * dt
        h_mid = h[k] + 0.5 * v_mid[2] * dt
        wie, wen = _omega_in(lat_mid, h_mid, v_mid, rotate_earth)
        zeta = (wie + wen) * dt
        # velocity: rotate the body increment to n at t_k, then account for n turning by zeta/2
        dv_n0 = _qrot(quat[k], dv_b)
        dv_n = dv_n0 - 0.5 * _cross(zeta, dv_n0)
        g = _gravity(lat_mid, h_mid)
        cor = _cross(2.0 * wie + wen, v_mid)
        v_new = vel[k] + dv_n + (np.array([0.0, 0.0, -g]) - cor) * dt
        if not with_height:
            v_new[2] = 0.0
        # attitude
        qn = _qexp(-zeta)
        qb = _qexp(theta)
        q = _qmul(qn, _qmul(quat[k], qb))
        q = q / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        # position, trapezoid
        vm = 0.5 * (vel[k] + v_new)
        h_new = h[k] + vm[2] * dt if with_height else h[k]
        hm = 0.5 * (h[k] + h_new)
        rn, re = _radii(lat[k] + 0.5 * vm[1] / rn * dt, hm)
        lat_new = lat[k] + vm[1] / rn * dt
        latm = 0.5 * (lat[k] + lat_new)
        lon[k + 1] = lon[k] + vm[0] / (re * np.cos(latm)) * dt
        lat[k + 1] = lat_new
        h[k + 1] = h_new
        v_prev = vel[k].copy()
        vel[k + 1] = v_new
        quat[k + 1] = q


def mechanize(time_s, gyro_b, accel_b, *, lat0_rad: float, lon0_rad: float, h0_m: float = 0.0,
              vel0_n=(0.0, 0.0, 0.0), attitude0: Rotation | None = None, rpy0=None,
              rotate_earth: bool = True, with_height: bool = True) -> Trajectory:
    """Integrate rate-type IMU samples from an initial position, velocity and attitude.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Sample times, s, strictly increasing.
    gyro_b : ndarray, shape (n, 3)
        Angular rate of the body relative to inertial space, rad/s.
    accel_b : ndarray, shape (n, 3)
        Specific force, m/s².
    lat0_rad, lon0_rad, h0_m : float
        Initial geodetic position, rad and m.
    vel0_n : array_like, shape (3,)
        Initial ENU velocity, m/s.
    attitude0 : scipy Rotation, optional
        Initial attitude ``b -> n``. Or give ``rpy0`` (roll, pitch, yaw in rad).
    rotate_earth : bool
        Model the Earth's rotation (gyros sense it; Coriolis acts). Turn off only for data
        generated without it.
    with_height : bool
        Integrate the (unstable) vertical channel; if False, height stays at ``h0_m`` and
        vertical velocity at zero.

    Returns
    -------
    Trajectory
    """
    t = np.ascontiguousarray(time_s, dtype=float)
    gyro = np.ascontiguousarray(gyro_b, dtype=float)
    accel = np.ascontiguousarray(accel_b, dtype=float)
    if t.ndim != 1 or t.size < 1:
        raise ValueError(f"time_s must be 1-D and non-empty (got shape {t.shape})")
    for name, x in (("gyro_b", gyro), ("accel_b", accel)):
        if x.shape != (t.size, 3):
            raise ValueError(f"{name} must have shape ({t.size}, 3) (got {x.shape})")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name} holds NaN or inf")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("time_s must be strictly increasing")
    if attitude0 is None:
        if rpy0 is None:
            raise ValueError("give the initial attitude as attitude0 (a Rotation) or rpy0")
        r, p, y = rpy0
        attitude0 = Rotation.from_euler("ZYX", [y, p, r])
    n = t.size
    lat = np.empty(n); lon = np.empty(n); h = np.empty(n)
    vel = np.empty((n, 3)); quat = np.empty((n, 4))
    lat[0], lon[0], h[0] = lat0_rad, lon0_rad, h0_m
    vel[0] = np.asarray(vel0_n, float)
    if not with_height:
        vel[0, 2] = 0.0
    quat[0] = quat_from_rotation(attitude0)
    _integrate(t, gyro, accel, lat, lon, h, vel, quat, bool(rotate_earth), bool(with_height))
    return Trajectory(t, lat, lon, h, vel, quat)
