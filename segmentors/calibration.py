"""Probability calibration: temperature scaling and the expected calibration error."""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import log_softmax

__all__ = ["fit_temperature", "expected_calibration_error"]


def fit_temperature(logits, y_index) -> float:
    """The temperature T minimising the NLL of ``softmax(logits / T)`` on held-out data
    (Guo et al., 2017). ``y_index``: the column of the true class per row."""
    logits = np.asarray(logits, float)
    y_index = np.asarray(y_index, int)

    def nll(log_t):
        lp = log_softmax(logits / np.exp(log_t), axis=1)
        return -np.mean(lp[np.arange(y_index.size), y_index])

    res = minimize_scalar(nll, bounds=(np.log(0.05), np.log(20.0)), method="bounded")
    return float(np.exp(res.x))


def expected_calibration_error(proba, y_index, n_bins: int = 15) -> float:
    """ECE: the gap between confidence and accuracy, averaged over equal-width confidence bins."""
    proba = np.asarray(proba, float)
    y_index = np.asarray(y_index, int)
    conf = proba.max(axis=1)
    correct = proba.argmax(axis=1) == y_index
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    b = np.clip(np.digitize(conf, edges[1:-1]), 0, n_bins - 1)
    ece = 0.0
    for k in range(n_bins):
        m = b == k
        if m.any():
            ece += m.mean() * abs(correct[m].mean() - conf[m].mean())
    return float(ece)
