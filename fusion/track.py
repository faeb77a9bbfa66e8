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
    s_m : (n,) the position reported: the joint filter's posterior median of the distance
        along the route, m (it minimises the expected absolute error; see
        :mod:`fusion.estimators.joint_readout`)
    s_mean_m : (n,) the posterior mean, m
    s_sd_m : (n,) the posterior sd about the mean, m (nothing added afterwards):
        ``s_mean_m ± 2 s_sd_m`` is the 2-sigma band
    s_map_m : (n,) the most probable position cell's centre, m
    s_q05_m, s_q95_m : (n,) the 5 % and 95 % quantiles, m
    multimodal : (n,) bool, the belief has more than one separate mode
    speed_mps : (n,) posterior mean speed, m/s
    segment_raw : (n,) the segmentor's most probable segment
    segment_paper : (n,) the paper's logic L applied to ``segment_raw``
    segment_hmm : (n,) the segment-level HMM's most probable segment
    posterior : (n, n_segments) the segment-level HMM's filtered posterior
    proba : (n, n_segments) the segmentor's probabilities
    midpoints_m : (n_segments,) segment midpoints, m
    log_evidence : (n,) log normaliser of each window in the joint filter
    on_route_prob : (n,) the joint filter's chance that the vehicle is on the route rather
        than off it (beside ``s_m``: a detour, a car park)
    s_smooth_m, s_smooth_mean_m, s_smooth_sd_m, on_route_prob_smooth : (n,) or None, the
        forward-backward (smoothed) posterior median, mean, sd and chance of being on the route, when
        ``locate(..., smooth=True)``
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
    s_map_m: np.ndarray
    s_q05_m: np.ndarray
    s_q95_m: np.ndarray
    multimodal: np.ndarray
    log_evidence: np.ndarray
    source: str | None = None
    s_smooth_m: np.ndarray | None = None
    s_smooth_sd_m: np.ndarray | None = None
    on_route_prob: np.ndarray | None = None
    on_route_prob_smooth: np.ndarray | None = None
    s_mean_m: np.ndarray | None = None
    s_smooth_mean_m: np.ndarray | None = None

    @classmethod
    def from_steps(cls, time_s, steps, proba, midpoints_m, source=None) -> "Track":
        """A track from the fuser's per-window answers (``fusion.fuser.FuserStep``)."""
        n_seg = np.size(midpoints_m)
        col = lambda f: np.array([getattr(s.joint, f) for s in steps], float)  # noqa: E731
        ints = lambda f: np.array([getattr(s, f) for s in steps], int)  # noqa: E731
        post = np.array([s.hmm_posterior for s in steps]) if steps else np.zeros((0, n_seg))
        return cls(np.asarray(time_s, float), col("s_m"), col("s_sd_m"), col("speed_mps"), ints("segment_raw"),
                   ints("segment_paper"), ints("segment_hmm"), post, np.asarray(proba).reshape(-1, n_seg),
                   np.asarray(midpoints_m), col("s_map_m"), col("s_q05_m"), col("s_q95_m"),
                   np.array([s.joint.multimodal for s in steps], bool), col("log_evidence"), source,
                   on_route_prob=col("on_route_prob"), s_mean_m=col("s_mean_m"))

    def to_geojson(self, route, path=None, *, bands: bool = True, overwrite: bool = False):
        """The track as GeoJSON (:mod:`fusion.io.geojson`): a dict, or written to ``path``."""
        from .io.geojson import track_to_geojson, write_geojson

        if path is None:
            return track_to_geojson(self, route, bands=bands, name=self.source)
        return write_geojson(self, route, path, bands=bands, overwrite=overwrite)

    def s_of(self, estimator: str) -> np.ndarray:
        """Along-track estimate of one estimator: 'fused', 'smoothed', 'hmm', 'paper' or 'raw'."""
        if estimator == "fused":
            return self.s_m
        if estimator == "smoothed":
            if self.s_smooth_m is None:
                raise ValueError("this track was not smoothed: locate(..., smooth=True)")
            return self.s_smooth_m
        seg = {"hmm": self.segment_hmm, "paper": self.segment_paper, "raw": self.segment_raw}.get(estimator)
        if seg is None:
            raise ValueError(f"estimator must be 'fused', 'hmm', 'paper' or 'raw' (got {estimator!r})")
        return self.midpoints_m[seg]

    def __len__(self) -> int:
        return int(self.time_s.size)
