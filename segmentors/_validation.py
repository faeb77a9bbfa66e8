"""Input checks shared by the segmentors."""
from __future__ import annotations

import numpy as np


def check_windows(X, *, name: str = "X") -> np.ndarray:
    """X as float64 of shape (n_windows, n_samples, n_channels), finite, non-empty."""
    if hasattr(X, "ndim") is False and not isinstance(X, (list, tuple)):
        raise TypeError(f"{name} must be an array of shape (n_windows, n_samples, n_channels) "
                        f"(got {type(X).__name__})")
    X = np.asarray(X, dtype=float)
    if X.ndim != 3:
        raise ValueError(f"{name} must have 3 dimensions (n_windows, n_samples, n_channels); "
                         f"got {X.ndim} with shape {X.shape}")
    if X.shape[0] == 0:
        raise ValueError(f"{name} holds no windows (shape {X.shape})")
    if X.shape[1] < 4:
        raise ValueError(f"{name} windows need at least 4 samples (got {X.shape[1]})")
    if X.shape[2] < 1:
        raise ValueError(f"{name} windows need at least 1 channel (got {X.shape[2]})")
    if not np.all(np.isfinite(X)):
        bad = np.argwhere(~np.isfinite(X))[0]
        raise ValueError(f"{name} holds NaN or inf (first at window {bad[0]}, sample {bad[1]}, "
                         f"channel {bad[2]}); clean or drop those windows first")
    return X


def check_labels(y, n: int) -> np.ndarray:
    y = np.asarray(y)
    if y.ndim != 1:
        raise ValueError(f"y must be 1-D (got shape {y.shape})")
    if y.shape[0] != n:
        raise ValueError(f"X has {n} windows but y has {y.shape[0]} labels")
    if not np.issubdtype(y.dtype, np.integer):
        if np.issubdtype(y.dtype, np.floating) and np.all(np.isfinite(y)) and np.all(y == np.round(y)):
            y = y.astype(int)
        else:
            raise ValueError(f"y must hold integer segment labels (got dtype {y.dtype})")
    classes = np.unique(y)
    if classes.size < 2:
        raise ValueError(f"y holds a single class ({classes.tolist()}); a segmentor needs at least 2")
    return y


def check_fitted(est, attr: str = "classes_") -> None:
    if not hasattr(est, attr):
        from sklearn.exceptions import NotFittedError

        raise NotFittedError(f"this {type(est).__name__} is not fitted yet: call fit(X, y) first")


def check_shape_matches(est, X: np.ndarray) -> None:
    want = (est.n_samples_, est.n_channels_)
    if X.shape[1:] != want:
        raise ValueError(f"{type(est).__name__} was fitted on windows of {want[0]} samples x "
                         f"{want[1]} channels; got {X.shape[1]} x {X.shape[2]}")
