"""A forward HMM over route segments: the paper's logic L made probabilistic.

States are the N segments. Between two windows the vehicle stays, advances one segment,
or (fast, short segments) two; with small probabilities it may be found one segment back
(the estimate overshot) or anywhere (recovery after a long misclassification). The
advance probabilities follow the distance travelled in the window, from the along-route
speed: for a position uniform within the current segment and a travelled distance
``D ~ N(v dt, sd²)``, ``P(move k) = P(floor(u + D / L) = k)``.

Emissions are the segmentor's calibrated probabilities turned into scaled likelihoods
``p(i | x) / prior(i)``, mixed with a little of the uniform distribution so that one
confident mistake cannot zero the true state.

In the limit of one-hot emissions (``emission_floor -> 0``), only stay/advance moves, a
stay probability above the advance one and a hard decision each step (``hard=True``),
the filter's decision is exactly the paper's L.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

__all__ = ["HMMConfig", "move_probabilities", "transition_matrix", "forward_step", "forward_filter"]


@dataclass(frozen=True)
class HMMConfig:
    back_prob: float = 0.01        # P(found one segment back)
    relocate_prob: float = 1e-4    # P(anywhere), spread uniformly
    #: share of the uniform distribution mixed into emissions: the most one window can
    #: weigh one segment against another (with N segments, (1 - f + f / N) / (f / N), to the
    #: emission power). A
    #: segmentor trained on one drive is sure of look-alike stretches, and four windows of
    #: "segment 2" moved a belief 3.9 km back; untuned (emission power 1), one training drive (``python -m
    #: fusion.benchmark one-drive``, car-one / car-quick), ours 17.9 / 21.8 m at 0.05 and
    #: 16.8 / 20.7 m at 0.2; the untuned sweep on car-quick's 12 drives, N = 10..160, 22.4 /
    #: 17.7 / 10.9 / 8.7 / 7.9 -> 23.0 / 16.6 / 10.7 / 8.5 / 7.8 m (commits 587982f ->
    #: d153842). :func:`fusion.tuning.tune`
    #: also tries 0.05 (:data:`fusion.tuning.EMISSION_FLOORS`). The price: each window also
    #: pulls less towards where the vehicle is: after a 30 s gap the tests' drive came back
    #: a window later (``tests/test_fusion.py``)
    emission_floor: float = 0.2
    #: tempering of emissions (< 1 trusts the segmentor less: its windows overlap and share
    #: their road, so each is not a new, independent look). :func:`fusion.tuning.tune` tries
    #: 0.05-1 on validation drives; on the seven tuned runs of docs/RESULTS.md it chose 0.1-0.7
    #: (0.35 in three). A model that cannot be tuned (one training drive) takes this default:
    #: ``python -m fusion.benchmark one-drive``, car-quick / car-one, ours 20.9 / 16.9 m at 1,
    #: 19.9 / 14.5 m at 0.5, 19.6 / 15.2 m at 0.35 (commit 92c267b)
    emission_power: float = 0.5
    max_move: int = 3              # largest forward move per window, segments
    hard: bool = False             # collapse to the MAP state each step (the L limit)

    def __post_init__(self):
        for name in ("back_prob", "relocate_prob", "emission_floor"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"HMMConfig.{name} must lie in [0, 1) (got {v!r})")
        if not self.emission_power > 0:
            raise ValueError(f"HMMConfig.emission_power must be positive (got {self.emission_power!r})")
        if not (isinstance(self.max_move, int) and 1 <= self.max_move <= 1000):
            raise ValueError(f"HMMConfig.max_move must be an integer in 1..1000 (got {self.max_move!r})")


def move_probabilities(dist_m: float, dist_sd_m: float, seg_len_m: float, max_move: int = 3) -> np.ndarray:
    """P(move k segments), k = 0..max_move, for a position uniform in the segment and a
    travelled distance ~ N(dist_m, dist_sd_m²). Quadrature over 16 positions."""
    u = (np.arange(16) + 0.5) / 16.0 * seg_len_m
    sd = max(dist_sd_m, 1e-6)
    edges = np.arange(0, max_move + 2) * seg_len_m  # segment k spans [k L, (k+1) L) ahead of 0
    cdf = ndtr((edges[None, :] - u[:, None] - dist_m) / sd)  # P(u + D < edge)
    p = np.diff(cdf, axis=1).mean(axis=0)
    p[0] += ndtr((0.0 - u - dist_m) / sd).mean()  # D negative: stays (no reversing)
    p[-1] += 1.0 - cdf[:, -1].mean()               # beyond the last: the largest move
    return p / p.sum()


def transition_matrix(n: int, moves: np.ndarray, cfg: HMMConfig) -> np.ndarray:
    """(n, n) row-stochastic matrix: ``T[i, j] = P(j at t | i at t-1)``. The last segment absorbs."""
    T = np.zeros((n, n))
    idx = np.arange(n)
    for k, p in enumerate(moves):
        T[idx, np.minimum(idx + k, n - 1)] += p * (1.0 - cfg.back_prob - cfg.relocate_prob)
    T[idx, np.maximum(idx - 1, 0)] += cfg.back_prob
    T += cfg.relocate_prob / n
    return T / T.sum(axis=1, keepdims=True)


def _apply_moves(alpha, moves, cfg):
    """``alpha @ T`` for the banded T of :func:`transition_matrix`, in O(n)."""
    n = alpha.size
    out = np.zeros(n)
    w = 1.0 - cfg.back_prob - cfg.relocate_prob
    for k, p in enumerate(moves):
        if k == 0:
            out += p * w * alpha
        else:
            out[k:] += p * w * alpha[:-k] if k < n else 0.0
            out[-1] += p * w * alpha[max(n - k, 0):].sum()
    out[:-1] += cfg.back_prob * alpha[1:]
    out[0] += cfg.back_prob * alpha[0]
    out += cfg.relocate_prob * alpha.sum() / n
    return out


def emission_likelihood(proba, prior, cfg: HMMConfig) -> np.ndarray:
    """Scaled likelihoods from segmentor probabilities: shape (..., n)."""
    p = np.asarray(proba, float) / np.maximum(prior, 1e-12)
    p = p / p.sum(axis=-1, keepdims=True)
    n = p.shape[-1]
    p = (1.0 - cfg.emission_floor) * p + cfg.emission_floor / n
    return p ** cfg.emission_power


def forward_step(alpha, moves, likelihood, cfg: HMMConfig):
    """One predict + update; returns (posterior, log evidence of this step)."""
    pred = _apply_moves(alpha, moves, cfg)
    post = pred * likelihood
    z = post.sum()
    if not np.isfinite(z) or z <= 0:
        post = pred
        z = 1.0
    post = post / post.sum()
    if cfg.hard:
        m = int(np.argmax(post))
        post = np.zeros_like(post)
        post[m] = 1.0
    return post, float(np.log(z))


def forward_filter(likelihoods, moves_per_step, cfg: HMMConfig, *, initial=None):
    """Filter a whole sequence: likelihoods (T, n), moves_per_step (T, max_move + 1).
    Returns posteriors (T, n). ``initial``: the distribution before the first window
    (default: the first segment)."""
    L = np.asarray(likelihoods, float)
    T_, n = L.shape
    if initial is None:
        alpha = np.zeros(n)
        alpha[0] = 1.0
    else:
        alpha = np.asarray(initial, float) / np.sum(initial)
    out = np.empty((T_, n))
    for t in range(T_):
        alpha, _ = forward_step(alpha, moves_per_step[t], L[t], cfg)
        out[t] = alpha
    return out
