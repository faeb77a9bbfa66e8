"""What one window of the joint filter (:mod:`fusion.estimators.joint`) reports, from the
marginals of its belief over position and speed: the posterior median, mean and sd of the
distance along the route, the most probable cell, the 5 % and 95 % quantiles, the mean speed,
whether the belief has more than one mode, and the chance of being on the route.

The position reported (``s_m``) is the posterior median. Of all the points one could report
from a belief, the median minimises the expected absolute error along the route, which is
what a user of a position along a road pays for (and what the benchmark scores). The mean
minimises the squared error instead, and where the belief has two modes it falls between
them, in a place the filter thinks the vehicle is not. The sd is the spread about the mean,
``s_mean_m ± 2 s_sd_m`` is the Gaussian band, and ``[s_q05_m, s_q95_m]`` the 90 % interval.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .joint_config import JointGrid

__all__ = ["JointEstimate", "estimate_from_marginals"]


class JointEstimate(NamedTuple):
    """What one window reports."""

    s_m: float            #: the position reported: posterior median of the distance along the route, m
    s_sd_m: float         #: posterior sd (about the mean), m
    s_map_m: float        #: the most probable cell's centre, m
    s_q05_m: float        #: 5 % quantile, m
    s_q95_m: float        #: 95 % quantile, m
    s_mean_m: float       #: posterior mean, m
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
    and the median are linear inside a cell."""
    p_on = on / (on + off) if off > 0 and on + off > 0 else 1.0
    m, v = np.asarray(m, float), np.asarray(v, float)
    tot = m.sum()
    m, v = m / tot, v / tot
    c = g.centres_m
    mean = float(m @ c)
    var = float(m @ (c - mean) ** 2) + g.cell_m ** 2 / 12.0
    cdf = np.cumsum(m)
    q = []
    for p in (0.05, 0.5, 0.95):
        i = min(int(np.searchsorted(cdf, p)), c.size - 1)
        lo = cdf[i - 1] if i else 0.0
        f = (p - lo) / max(m[i], 1e-300)
        q.append(float((i + min(max(f, 0.0), 1.0)) * g.cell_m))
    return JointEstimate(q[1], float(np.sqrt(var)), float(c[int(np.argmax(m))]), q[0], q[2], mean,
                         float(v @ g.speeds_mps), _multimodal(m, g), float(log_evidence), p_on)


def _multimodal(m: np.ndarray, g: JointGrid) -> bool:
    """More than one mode: segment masses with two local maxima, non-adjacent, each >= 0.1."""
    seg = np.bincount(g.segment, weights=m, minlength=g.n_segments)
    padded = np.concatenate([[-1.0], seg, [-1.0]])
    peaks = np.flatnonzero((seg >= padded[:-2]) & (seg > padded[2:]) & (seg >= 0.1))
    return bool(peaks.size >= 2 and (peaks[-1] - peaks[0]) >= 2)
