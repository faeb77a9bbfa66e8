"""What one window of the joint filter (:mod:`fusion.estimators.joint`) reports, from the
marginals of its belief over position and speed: the posterior mean and sd of the distance
along the route, the most probable cell, the 5 % and 95 % quantiles, the mean speed, whether
the belief has more than one mode, and the chance of being on the route.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .joint_config import JointGrid

__all__ = ["JointEstimate", "estimate_from_marginals"]


class JointEstimate(NamedTuple):
    """What one window reports."""

    s_m: float            #: posterior mean of the distance along the route, m
    s_sd_m: float         #: posterior sd, m
    s_map_m: float        #: the most probable cell's centre, m
    s_q05_m: float        #: 5 % quantile, m
    s_q95_m: float        #: 95 % quantile, m
    speed_mps: float      #: posterior mean speed, m/s
    multimodal: bool      #: the belief has more than one separate mode holding >= 10 % each
    log_evidence: float   #: log of this window's normaliser
    on_route_prob: float = 1.0  #: chance that the vehicle is on the route, not off it beside that place


def estimate_from_marginals(m: np.ndarray, v: np.ndarray, on: float, off: float, g: JointGrid,
                            log_evidence: float = 0.0) -> JointEstimate:
    """What a window reports, from the marginals of its belief over the fine cells ``m``
    (the off-route layer's mass included, alongside its place) and over the speed bins
    ``v``, and the masses on and off the route (:func:`fusion.estimators.joint_kernels._marginals`
    gives all four). The sd includes a cell's own spread (``cell_m² / 12``); the quantiles
    are linear inside a cell."""
    p_on = on / (on + off) if off > 0 and on + off > 0 else 1.0
    m, v = np.asarray(m, float), np.asarray(v, float)
    tot = m.sum()
    m, v = m / tot, v / tot
    c = g.centres_m
    mean = float(m @ c)
    var = float(m @ (c - mean) ** 2) + g.cell_m ** 2 / 12.0
    cdf = np.cumsum(m)
    q = []
    for p in (0.05, 0.95):
        i = min(int(np.searchsorted(cdf, p)), c.size - 1)
        lo = cdf[i - 1] if i else 0.0
        f = (p - lo) / max(m[i], 1e-300)
        q.append(float((i + min(max(f, 0.0), 1.0)) * g.cell_m))
    return JointEstimate(mean, float(np.sqrt(var)), float(c[int(np.argmax(m))]), q[0], q[1],
                         float(v @ g.speeds_mps), _multimodal(m, g), float(log_evidence), p_on)


def _multimodal(m: np.ndarray, g: JointGrid) -> bool:
    """More than one mode: segment masses with two local maxima, non-adjacent, each >= 0.1."""
    seg = np.bincount(g.segment, weights=m, minlength=g.n_segments)
    padded = np.concatenate([[-1.0], seg, [-1.0]])
    peaks = np.flatnonzero((seg >= padded[:-2]) & (seg > padded[2:]) & (seg >= 0.1))
    return bool(peaks.size >= 2 and (peaks[-1] - peaks[0]) >= 2)
