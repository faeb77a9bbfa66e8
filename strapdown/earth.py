"""WGS-84 Earth: constants, normal gravity, radii of curvature, Earth rate in ENU.

Constants are the defining WGS-84 values (NIMA TR8350.2, 3rd ed., 2000, tables 3.1 and 3.4):
semi-major axis, flattening, Earth rotation rate, and the Somigliana normal-gravity
constants at the equator and the pole.
"""
from __future__ import annotations

import numpy as np

#: Radians per degree and degrees per radian.
DEG = np.pi / 180.0
RAD = 180.0 / np.pi

#: WGS-84 semi-major axis, m.
A = 6378137.0
#: WGS-84 flattening.
F = 1.0 / 298.257223563
#: First eccentricity squared.
E2 = F * (2.0 - F)
#: Earth rotation rate, rad/s.
OMEGA_IE = 7.292115e-5
#: Normal gravity at the equator and at the pole, m/s² (TR8350.2 table 3.4).
GAMMA_E = 9.7803253359
GAMMA_P = 9.8321849378
_B = A * (1.0 - F)
_K = (_B * GAMMA_P) / (A * GAMMA_E) - 1.0  # Somigliana constant
_M = OMEGA_IE ** 2 * A ** 2 * _B / 3.986004418e14  # omega² a² b / GM


def normal_gravity(lat_rad, h_m=0.0):
    """Magnitude of normal gravity, m/s²: Somigliana's formula with the second-order
    height correction of TR8350.2 eq. 4-3.

    Parameters
    ----------
    lat_rad : float or ndarray
        Geodetic latitude, rad.
    h_m : float or ndarray
        Height above the ellipsoid, m.
    """
    s2 = np.sin(lat_rad) ** 2
    g0 = GAMMA_E * (1.0 + _K * s2) / np.sqrt(1.0 - E2 * s2)
    return g0 * (1.0 - 2.0 / A * (1.0 + F + _M - 2.0 * F * s2) * h_m + 3.0 / A ** 2 * h_m ** 2)


def radii(lat_rad, h_m=0.0):
    """Meridian and prime-vertical radii of curvature plus height, ``(R_N + h, R_E + h)``, m.

    ``R_N`` (north-south) is the meridian radius M, ``R_E`` (east-west) the prime vertical N.
    """
    s2 = np.sin(lat_rad) ** 2
    w = np.sqrt(1.0 - E2 * s2)
    r_e = A / w
    r_n = A * (1.0 - E2) / w ** 3
    return r_n + h_m, r_e + h_m


def earth_rate_n(lat_rad):
    """Earth rotation rate resolved in ENU, rad/s: ``[0, Ω cos φ, Ω sin φ]``."""
    lat = np.asarray(lat_rad, dtype=float)
    out = np.zeros(lat.shape + (3,))
    out[..., 1] = OMEGA_IE * np.cos(lat)
    out[..., 2] = OMEGA_IE * np.sin(lat)
    return out


def transport_rate_n(lat_rad, h_m, vel_n):
    """Rotation rate of the ENU frame relative to the Earth, rad/s, from ENU velocity."""
    vel_n = np.asarray(vel_n, dtype=float)
    rn, re = radii(lat_rad, h_m)
    out = np.empty(vel_n.shape)
    out[..., 0] = -vel_n[..., 1] / rn
    out[..., 1] = vel_n[..., 0] / re
    out[..., 2] = vel_n[..., 0] * np.tan(lat_rad) / re
    return out
