"""Speed of the segmentors on this machine: CNN inference (single window and batched),
hand-crafted features plus the forest, and CNN training time per epoch."""
from __future__ import annotations

import time

import numpy as np


def run(X, y, *, epochs_timed: int = 1, device: str = "auto", n_single: int = 200) -> dict:
    import torch

    from segmentors import CNNSegmentor, ForestSegmentor

    out = {"n_windows": int(X.shape[0]), "n_classes": int(np.unique(y).size)}
    t0 = time.perf_counter()
    cnn = CNNSegmentor(epochs=epochs_timed, progress=False, device=device, calibrate=False).fit(X, y)
    out["cnn_epoch_s"] = (time.perf_counter() - t0) / epochs_timed
    from segmentors.cnn import _device

    out["cnn_train_device"] = str(_device(device))       # where the epochs above ran
    out["cnn_inference_device"] = str(next(cnn.net_.parameters()).device)  # the fitted net is kept on the CPU
    out["cnn_single_ms"], out["cnn_batched_windows_per_s"] = _time_predict(cnn, X, n_single)
    t0 = time.perf_counter()
    forest = ForestSegmentor(n_jobs=1, random_state=0).fit(X, y)
    out["forest_fit_s"] = time.perf_counter() - t0
    out["forest_depths"] = forest.tree_depths_
    out["forest_single_ms"], out["forest_batched_windows_per_s"] = _time_predict(forest, X, n_single)
    # the parts: features alone, and scikit-learn's own predict_proba on the same trees
    from segmentors import handcrafted_features

    feats = _Timed(lambda W: handcrafted_features(W, rate_hz=forest.rate_hz))
    out["features_single_ms"], _ = _time_predict(feats, X, n_single)
    F = handcrafted_features(X, rate_hz=forest.rate_hz)
    sk = _Timed(forest.forest_.predict_proba)
    out["sklearn_forest_single_ms"], _ = _time_predict(sk, F, n_single)
    out["torch_threads"] = torch.get_num_threads()
    return out


class _Timed:
    """Anything callable on a batch, timed like an estimator's predict_proba."""

    def __init__(self, fn):
        self.predict_proba = fn


def _time_predict(est, X, n_single: int) -> tuple[float, float]:
    """(ms per single-window call, windows per second in one batched call)."""
    est.predict_proba(X[:1])  # warm up
    t0 = time.perf_counter()
    for i in range(n_single):
        k = i % X.shape[0]
        est.predict_proba(X[k:k + 1])
    single_ms = (time.perf_counter() - t0) / n_single * 1e3
    t0 = time.perf_counter()
    est.predict_proba(X)
    return single_ms, X.shape[0] / (time.perf_counter() - t0)


def format_table(r: dict) -> str:
    return "\n".join([
        f"segmentor speed on {r['n_windows']} windows, {r['n_classes']} classes",
        f"  CNN (paper size): training {r['cnn_epoch_s']:.1f} s per epoch on {r['cnn_train_device']}; inference on "
        f"{r['cnn_inference_device']} {r['cnn_single_ms']:.2f} ms per single window, "
        f"{r['cnn_batched_windows_per_s']:.0f} windows/s batched",
        f"  features + forest: {r['forest_single_ms']:.2f} ms per single window (n_jobs=1), "
        f"{r['forest_batched_windows_per_s']:.0f} windows/s batched; tree depths {r['forest_depths']}; "
        f"fit {r['forest_fit_s']:.1f} s",
        f"    of which features {r['features_single_ms']:.2f} ms per single window; scikit-learn's own "
        f"predict_proba on the same trees {r['sklearn_forest_single_ms']:.2f} ms (ours walks a flat node table)",
    ])
