"""Versions and metadata stored beside saved models."""
from __future__ import annotations

import platform


def versions() -> dict:
    import numpy
    import sklearn

    out = {"python": platform.python_version(), "numpy": numpy.__version__, "sklearn": sklearn.__version__,
           "segmentors_format": 1}
    try:
        import torch

        out["torch"] = torch.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


def check_meta(meta: dict, path, *, expect_kind: str, n_samples=None, n_channels=None) -> None:
    if meta.get("kind") != expect_kind:
        raise ValueError(f"{path}: holds a {meta.get('kind')!r} model, not a {expect_kind!r} one")
    if n_samples is not None and (meta["n_samples"], meta["n_channels"]) != (n_samples, n_channels):
        raise ValueError(
            f"{path}: the model was trained on windows of {meta['n_samples']} samples x "
            f"{meta['n_channels']} channels, not {n_samples} x {n_channels}")
