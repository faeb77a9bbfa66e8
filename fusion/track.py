"""What the positioner gives: a track along the route, one row per window."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Track"]


@dataclass
class Track:
    """Position estimates per window.

    Attributes
    ----------
    time_s : (n,) centre time of each window, s
    s_m : (n,) fused along-track distance (HMM + Kalman filter), m
    s_sd_m : (n,) its 1-sigma uncertainty, m: the Kalman filter's variance plus the second
        moment of the HMM posterior about ``s_m`` (segment midpoints), so that it also covers
        the HMM's doubt between segments
    kf_sd_m : (n,) the Kalman filter's own 1-sigma, m (narrower: it trusts the HMM fully)
    speed_mps : (n,) fused speed, m/s
    segment_raw : (n,) the segmentor's most probable segment
    segment_paper : (n,) the paper's logic L applied to ``segment_raw``
    segment_hmm : (n,) the HMM's most probable segment
    posterior : (n, n_segments) the HMM's filtered posterior
    proba : (n, n_segments) the segmentor's probabilities
    midpoints_m : (n_segments,) segment midpoints, m
    resets : (n,) bool, windows where the Kalman filter restarted on the HMM
    """

    time_s: np.ndarray
    s_m: np.ndarray
    s_sd_m: np.ndarray
    speed_mps: np.ndarray
    segment_raw: np.ndarray
    segment_paper: np.ndarray
    segment_hmm: np.ndarray
    posterior: np.ndarray
    proba: np.ndarray
    midpoints_m: np.ndarray
    resets: np.ndarray
    source: str | None = None
    kf_sd_m: np.ndarray | None = None

    def s_of(self, estimator: str) -> np.ndarray:
        """Along-track estimate of one estimator: 'fused', 'hmm', 'paper' or 'raw'."""
        if estimator == "fused":
            return self.s_m
        seg = {"hmm": self.segment_hmm, "paper": self.segment_paper, "raw": self.segment_raw}.get(estimator)
        if seg is None:
            raise ValueError(f"estimator must be 'fused', 'hmm', 'paper' or 'raw' (got {estimator!r})")
        return self.midpoints_m[seg]

    def __len__(self) -> int:
        return int(self.time_s.size)
