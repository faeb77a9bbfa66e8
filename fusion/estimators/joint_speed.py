"""The joint filter's speed model (:mod:`fusion.estimators.joint`): the speed's random walk
with its wide part, the contraction of the pull towards the route's speed profile, and how much
of that pull a window gets."""
from __future__ import annotations

import numpy as np
from scipy.special import ndtr

__all__ = ["speed_transition", "speed_step", "speed_shift", "CONTROL_EXTRA_STEP_MPS", "contraction", "pull_weight", "PULL_LEVELS"]

#: the profile's pull weight (:func:`pull_weight`) is rounded to this many levels, so that a
#: drive's motion models stay a few cached ones
PULL_LEVELS = 16


def speed_transition(speeds: np.ndarray, sd: float) -> np.ndarray:
    """(n, n) row-stochastic matrix: ``T[j, k] = P(bin k | bin j)`` for a Gaussian step of
    ``sd``, integrated over each bin (edges halfway between centres), truncated to the
    grid and to the bins holding at least 1e-9."""
    n = speeds.size
    step = speeds[1] - speeds[0] if n > 1 else 1.0
    edges = np.concatenate([[-np.inf], 0.5 * (speeds[1:] + speeds[:-1]), [np.inf]])
    if sd <= 0:
        return np.eye(n)
    cdf = ndtr((edges[None, :] - speeds[:, None]) / max(sd, 1e-3 * step))
    T = np.diff(cdf, axis=1)
    T[T < 1e-9] = 0.0          # beyond about 6 sigma: a shorter band, renormalised
    return T / T.sum(axis=1, keepdims=True)


#: the control's extra sd (:func:`speed_step`) is rounded to this, m/s, so that a drive's
#: speed steps stay a few cached ones
CONTROL_EXTRA_STEP_MPS = 0.25


def speed_step(speeds: np.ndarray, cfg, dt: float, *, control: bool = False, extra_sd: float = 0.0) -> np.ndarray:
    """The speed's change over ``dt`` (``cfg``: a :class:`JointFilterConfig`): the walk of
    ``accel_sd_mps2`` with the share ``accel_tail_prob`` of ``accel_tail_sd_mps2``, the hard
    accelerations and stops (a mixture of two :func:`speed_transition` matrices). With
    ``control`` the core of the walk is ``control_sd_mps2`` instead: what is left of the
    change once the dead reckoning's own change of speed has moved it (:func:`speed_shift`),
    widened in quadrature by ``extra_sd`` (m/s over the step: the part of that change that
    was a correction of the dead reckoning's level, not motion)."""
    core = cfg.control_sd_mps2 * dt if control else cfg.accel_sd_mps2 * dt
    if control and extra_sd > 0:
        core = float(np.hypot(core, extra_sd))
    T = speed_transition(speeds, core)
    if control and cfg.control_wide_prob > 0:
        mid = speed_transition(speeds, cfg.control_wide_sd_mps2 * dt)
        T = (1.0 - cfg.control_wide_prob) * T + cfg.control_wide_prob * mid
    if cfg.accel_tail_prob > 0:
        wide = speed_transition(speeds, cfg.accel_tail_sd_mps2 * dt)
        T = (1.0 - cfg.accel_tail_prob) * T + cfg.accel_tail_prob * wide
    return T


def _to_positions(y: np.ndarray) -> np.ndarray:
    """(n, n) row-stochastic matrix: speed bin ``k`` goes to the fractional bin ``y[k]``
    (within ``[0, n - 1]``), split linearly between the two nearest bins."""
    n = y.size
    k0 = np.minimum(np.floor(y).astype(int), n - 1)
    f = y - k0
    S = np.zeros((n, n))
    S[np.arange(n), k0] = 1.0 - f
    up = k0 + 1 < n
    S[np.flatnonzero(up), k0[up] + 1] += f[up]
    return S


def speed_shift(n: int, x: float) -> np.ndarray:
    """(n, n) row-stochastic matrix: speed bin ``k`` goes to ``k + x`` (``x`` in bins, of
    either sign), split linearly between the two nearest bins and held at the grid's ends
    (no speed below the first bin or above the last)."""
    return _to_positions(np.clip(np.arange(n) + float(x), 0.0, n - 1.0))


def contraction(n: int, s: float) -> np.ndarray:
    """(n, n) row-stochastic matrix: speed bin ``k`` goes to ``s k`` (``0 <= s <= 1``), split
    linearly between the two nearest bins."""
    return _to_positions(s * np.arange(n))


def pull_weight(speed_sd_mps: float, trust_sd_mps: float) -> float:
    """How much of the speed profile's pull a window gets, in [0, 1]: ``r² / (r² + t²)``
    with ``r`` the dead-reckoned speed's sd and ``t`` = ``trust_sd_mps``, the weight a
    Gaussian fusion of the two would give the profile were its spread ``t``. A dead
    reckoning that knows its speed to ``r`` << ``t`` leaves the speed its own; one that has
    lost it (``r`` >> ``t``, or the front end's "unknown", 30 m/s) hands it to the profile.
    ``trust_sd_mps = 0``: the full pull whatever the dead reckoning says."""
    if trust_sd_mps <= 0:
        return 1.0
    r2 = float(speed_sd_mps) ** 2
    if not np.isfinite(r2):
        return 1.0
    return r2 / (r2 + trust_sd_mps ** 2)
