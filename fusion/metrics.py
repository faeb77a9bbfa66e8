"""The paper's measures (Or et al., section III-B) and errors of continuous estimates."""
from __future__ import annotations

import numpy as np

from .route import Route

__all__ = ["segment_metrics", "distance_errors"]


def distance_errors(route: Route, s_est, s_true) -> np.ndarray:
    """2-D distance between the points at along-track ``s_est`` and ``s_true``, m."""
    e1, n1 = route.enu_at(s_est)
    e2, n2 = route.enu_at(s_true)
    return np.hypot(e1 - e2, n1 - n2)


def segment_metrics(route: Route, n_segments: int, seg_est, s_true) -> dict:
    """acc, 2-acc (within one segment), mean and max distance of segment midpoints."""
    seg_true = route.segment_of(s_true, n_segments)
    mids = route.segments(n_segments).midpoints_m
    d = distance_errors(route, mids[np.asarray(seg_est, int)], s_true)
    return {"acc": float(np.mean(seg_est == seg_true)),
            "acc2": float(np.mean(np.abs(np.asarray(seg_est) - seg_true) <= 1)),
            "mean_dist_m": float(d.mean()), "max_dist_m": float(d.max())}
