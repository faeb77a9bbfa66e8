"""The paper's logic L (Or et al., Algorithm 1): accept the classifier's segment only if it
is the previous one or the next one; otherwise keep the previous."""
from __future__ import annotations

import numpy as np

__all__ = ["paper_logic"]


def paper_logic(raw_segments, *, start: int = 0) -> np.ndarray:
    """Apply L to a sequence of raw segment indices (0-based; the paper's ``S_-2 = 1`` is
    ``start=0``). Returns the accepted segment per window."""
    raw = np.asarray(raw_segments, dtype=int)
    out = np.empty_like(raw)
    prev = int(start)
    for t, s in enumerate(raw):
        if 0 <= s - prev <= 1:
            prev = int(s)
        out[t] = prev
    return out
