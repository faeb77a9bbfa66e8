"""The inverse of mechanization: what a perfect IMU measures along a trajectory.

Given geodetic position and attitude as functions of time, the ideal readings follow from
the navigation equations in the ENU frame, exactly the ones :func:`strapdown.mechanize`
integrates:

- ``f_n = dv_n/dt + (2 ω_ie + ω_en) × v_n − g_n`` and ``f_b = C_bn f_n``;
- ``ω_ib_b = ω_nb_b + C_bn (ω_ie + ω_en)``,

with ``g_n = [0, 0, −γ(φ, h)]`` (normal gravity). Position and attitude are interpolated by
cubic splines (scipy ``CubicSpline`` and ``RotationSpline``) and differentiated
analytically.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, RotationSpline

from . import earth

__all__ = ["IdealImu", "imu_from_trajectory"]


class IdealImu(NamedTuple):
    time_s: np.ndarray   #: shape (n,), s
    accel_b: np.ndarray  #: shape (n, 3), specific force, m/s²
    gyro_b: np.ndarray   #: shape (n, 3), angular rate relative to inertial space, rad/s
    vel_n: np.ndarray    #: shape (n, 3), ENU velocity along the trajectory, m/s


def imu_from_trajectory(time_s, lat_rad, lon_rad, h_m, attitude_nb: Rotation, *,
                        omega_nb_b=None, rotate_earth: bool = True) -> IdealImu:
    """Ideal specific force and angular rate along a position/attitude history.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Times, s, strictly increasing (n >= 4).
    lat_rad, lon_rad, h_m : ndarray, shape (n,)
        Geodetic position, rad and m.
    attitude_nb : scipy Rotation, length n
        Attitude body -> ENU.
    omega_nb_b : ndarray, shape (n, 3), optional
        The body's angular rate relative to the ENU frame, rad/s, when known in closed form
        (saves the rotation spline).
    rotate_earth : bool
        Include the Earth's rotation (what a real gyroscope senses).

    Returns
    -------
    IdealImu
    """
    t = np.asarray(time_s, float)
    lat = np.asarray(lat_rad, float)
    lon = np.asarray(lon_rad, float)
    h = np.asarray(h_m, float)
    if t.ndim != 1 or t.size < 4:
        raise ValueError(f"time_s must be 1-D with at least 4 samples (got shape {t.shape})")
    if np.any(np.diff(t) <= 0):
        raise ValueError("time_s must be strictly increasing")
    for name, x in (("lat_rad", lat), ("lon_rad", lon), ("h_m", h)):
        if x.shape != t.shape:
            raise ValueError(f"{name} must have shape {t.shape} (got {x.shape})")
    if len(attitude_nb) != t.size:
        raise ValueError(f"attitude_nb must hold {t.size} rotations (got {len(attitude_nb)})")
    s_lat, s_lon, s_h = CubicSpline(t, lat), CubicSpline(t, lon), CubicSpline(t, h)
    rn, re = earth.radii(lat, h)
    vel = np.column_stack([re * np.cos(lat) * s_lon(t, 1), rn * s_lat(t, 1), s_h(t, 1)])
    # dv/dt by the chain rule on v = (R_E+h) cos(lat) lon', (R_N+h) lat', h'
    s2 = np.sin(lat) ** 2
    w = np.sqrt(1.0 - earth.E2 * s2)
    dlat, ddlat = s_lat(t, 1), s_lat(t, 2)
    dlon, ddlon = s_lon(t, 1), s_lon(t, 2)
    dh, ddh = s_h(t, 1), s_h(t, 2)
    dw = -earth.E2 * np.sin(lat) * np.cos(lat) * dlat / w
    d_re = -earth.A / w ** 2 * dw + dh
    d_rn = -3.0 * earth.A * (1.0 - earth.E2) / w ** 4 * dw + dh
    acc = np.column_stack([
        d_re * np.cos(lat) * dlon - re * np.sin(lat) * dlat * dlon + re * np.cos(lat) * ddlon,
        d_rn * dlat + rn * ddlat,
        ddh,
    ])
    wie = earth.earth_rate_n(lat) * (1.0 if rotate_earth else 0.0)
    wen = earth.transport_rate_n(lat, h, vel)
    g = np.zeros_like(vel)
    g[:, 2] = -earth.normal_gravity(lat, h)
    f_n = acc + np.cross(2.0 * wie + wen, vel) - g
    f_b = attitude_nb.apply(f_n, inverse=True)
    if omega_nb_b is None:
        omega_nb_b = RotationSpline(t, attitude_nb)(t, 1)
    else:
        omega_nb_b = np.asarray(omega_nb_b, float)
        if omega_nb_b.shape != (t.size, 3):
            raise ValueError(f"omega_nb_b must have shape ({t.size}, 3) (got {omega_nb_b.shape})")
    gyro = omega_nb_b + attitude_nb.apply(wie + wen, inverse=True)
    return IdealImu(t, f_b, gyro, vel)
