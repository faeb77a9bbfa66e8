"""Along-route Kalman filter: state ``[s, v]`` (distance along the route, m; speed, m/s).

- Predict with constant velocity over the window, acceleration noise ``accel_sd``.
- Update with the dead-reckoned speed (``z = v``).
- Update with the HMM's segment posterior: the prior Gaussian over ``s`` is multiplied by
  the (tempered) posterior mass of each segment and moment-matched back to a Gaussian,
  using the truncated-normal moments of the prior on each segment. When the HMM is sure
  of a segment the prior barely reaches, the filter re-initialises on the HMM.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from strapdown.kalman import correct, predict

__all__ = ["AlongRouteKFConfig", "kf_predict", "kf_speed_update", "kf_segment_update"]

_SQ2PI = np.sqrt(2 * np.pi)


@dataclass(frozen=True)
class AlongRouteKFConfig:
    accel_sd: float = 0.7          # m/s² (white acceleration)
    speed_sd_floor: float = 1.0    # m/s added to the dead-reckoning speed uncertainty
    segment_power: float = 1.0     # tempering of the HMM posterior as a likelihood
    reset_confidence: float = 0.8  # HMM posterior above which an inconsistent KF is reset
    reset_prior_mass: float = 1e-3  # prior mass in the HMM's segment below which it is

    def __post_init__(self):
        if not self.accel_sd > 0 or not self.speed_sd_floor >= 0:
            raise ValueError("AlongRouteKFConfig: accel_sd must be > 0 and speed_sd_floor >= 0")
        if not 0 < self.segment_power <= 1:
            raise ValueError(f"AlongRouteKFConfig.segment_power must lie in (0, 1] (got {self.segment_power})")


def kf_predict(x, P, dt, cfg: AlongRouteKFConfig):
    F = np.array([[1.0, dt], [0.0, 1.0]])
    q = cfg.accel_sd ** 2
    Q = q * np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])
    return predict(x, P, F, Q)


def kf_speed_update(x, P, v_meas, v_sd, cfg: AlongRouteKFConfig):
    r = v_sd ** 2 + cfg.speed_sd_floor ** 2
    c = correct(x, P, [v_meas], np.array([[0.0, 1.0]]), np.array([[r]]))
    x = c.x.copy()
    x[1] = max(x[1], 0.0)
    return x, c.P


def _segment_moments(mu, var, edges):
    """Mass, mean and second moment of N(mu, var) on each interval [edges_i, edges_i+1)."""
    sd = np.sqrt(var)
    a = (edges[:-1] - mu) / sd
    b = (edges[1:] - mu) / sd
    pa, pb = np.exp(-0.5 * a * a) / _SQ2PI, np.exp(-0.5 * b * b) / _SQ2PI
    mass = ndtr(b) - ndtr(a)
    # first and second moments of the truncated standard normal times the mass
    m1 = pa - pb
    a_pa = np.zeros_like(a)
    b_pb = np.zeros_like(b)
    fa, fb = np.isfinite(a), np.isfinite(b)
    a_pa[fa] = a[fa] * pa[fa]
    b_pb[fb] = b[fb] * pb[fb]
    m2 = mass + a_pa - b_pb
    mean = mu * mass + sd * m1
    second = mu * mu * mass + 2 * mu * sd * m1 + var * m2
    return mass, mean, second


def kf_segment_update(x, P, posterior, edges, cfg: AlongRouteKFConfig):
    """Fuse the HMM's segment posterior into the KF; returns (x, P, reset: bool)."""
    edges_ext = edges.astype(float).copy()
    edges_ext[0], edges_ext[-1] = -np.inf, np.inf  # the ends collect what lies beyond
    mass, mean, second = _segment_moments(x[0], max(P[0, 0], 1e-6), edges_ext)
    w = np.power(np.maximum(posterior, 1e-300), cfg.segment_power)
    m = int(np.argmax(posterior))
    if posterior[m] > cfg.reset_confidence and mass[m] < cfg.reset_prior_mass:
        # the filter lost track: start again on the HMM's belief
        mids = 0.5 * (edges[:-1] + edges[1:])
        s_mean = float(np.sum(posterior * mids))
        s_var = float(np.sum(posterior * (mids - s_mean) ** 2) + (edges[1] - edges[0]) ** 2 / 12)
        x = np.array([s_mean, x[1]])
        P = np.array([[s_var, 0.0], [0.0, P[1, 1]]])
        return x, P, True
    z = np.sum(w * mass)
    if not np.isfinite(z) or z <= 0:
        return x, P, False
    s_new = np.sum(w * mean) / z
    var_new = max(np.sum(w * second) / z - s_new ** 2, 1e-4)
    # the update acts on s; v follows through the prior's linear regression of v on s:
    # v | s ~ N(v0 + g (s - s0), P11 - P10² / P00) with g = P10 / P00
    g = P[1, 0] / P[0, 0]
    v_new = x[1] + g * (s_new - x[0])
    p11 = P[1, 1] - P[1, 0] ** 2 / P[0, 0] + g * g * var_new
    cov = g * var_new
    x = np.array([s_new, v_new])
    P = np.array([[var_new, cov], [cov, max(p11, 1e-6)]])
    x[1] = max(x[1], 0.0)
    return x, P, False
