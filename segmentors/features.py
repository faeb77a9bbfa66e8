"""Hand-crafted features of the paper's appendix (Or et al.), vectorised across windows.

From the base channels (the paper's ``ω_x, ω_y, ω_z, a_x, a_y, a_z``; any count works)
come derived channels, as the appendix means them (its typos mended: ``ω_y`` listed twice
stands for ``ω_z``, and its couplet list repeats ``{ω_x, ω_z}`` where ``{ω_y, ω_z}`` is
meant):

- derivatives ``x^d`` (central differences x rate) and integrals ``x^i`` (cumulative
  trapezoid / rate);
- within each triplet of channels (gyro, accel), the six ordered quotients ``x/y, y/x,
  z/x, x/z, y/z, z/y``, and the same for the integrals;
- the amplitude of the Fourier coefficients ``|F{x}|`` (one-sided).

With 6 base channels that is 6 + 6 + 6 + 12 + 12 + 6 = 48 channels. Statistics:

- on the 42 non-Fourier channels, 12 each: mean, standard deviation, minimum, maximum,
  median, median absolute deviation, second moment, skewness, kurtosis, interquartile
  range, spectral entropy, and the largest over the smallest absolute value (504);
- on the 24 quotient channels, also the mean absolute deviation (24);
- on the 6 Fourier channels, the same statistics except spectral entropy (66);
- the signal magnitude area of each triplet of base, derivative, integral and Fourier
  channels (8);
- the correlation coefficient of each pair within those triplets (24);
- the coefficients of an order-2 vector autoregression of the base channels (2 x 6 x 6 =
  72).

That makes 698. The paper states 702; its list, read literally, cannot be counted to 702
either (it has repeats), and 4 features are unaccounted for. We keep the list as meant.

Quotients divide by values near zero: ``a / b`` is computed as ``a b / (b² + ε²)`` with
``ε`` a twentieth of ``b``'s RMS in the window, which equals ``a / b`` wherever ``|b| ≫ ε``
and stays finite everywhere. "Largest over smallest absolute value" uses the same guard.
"""
from __future__ import annotations

import numpy as np

from ._validation import check_windows

__all__ = ["handcrafted_features", "feature_names_out", "default_channel_names"]

_STATS = ("mean", "std", "min", "max", "median", "mad", "moment2", "skew", "kurtosis", "iqr",
          "spectral_entropy", "absmax_over_absmin")


def default_channel_names(n_channels: int) -> list[str]:
    """The preprocessing P's order ``[ax, ay, az, wx, wy, wz]`` for 6 channels; else c0, c1..."""
    if n_channels == 6:
        return ["ax", "ay", "az", "wx", "wy", "wz"]
    if n_channels == 3:
        return ["ax", "ay", "az"]
    return [f"c{i}" for i in range(n_channels)]


def _groups(n):
    """Channel triplets (the last group may be shorter)."""
    return [list(range(i, min(i + 3, n))) for i in range(0, n, 3)]


def _safe_div(a, b):
    """``a / b`` guarded near zero; a, b of shape (n, T, K), the guard per window and column."""
    eps = 0.05 * np.sqrt(np.mean(b * b, axis=1, keepdims=True)) + 1e-12
    return a * b / (b * b + eps * eps)


def _quotient_pairs(C):
    """Ordered pairs (i, j), i != j, within each triplet, in the order x/y, x/z, y/x, ..."""
    return [(i, j) for g in _groups(C) for i in g for j in g if i != j]


def _derived(X, rate_hz):
    """The 42 non-Fourier channels stacked as (n, T, K) in a fixed order, their names, the
    quotient part, the Fourier amplitudes, and the derivative and integral channels."""
    n, T, C = X.shape
    names = default_channel_names(C)
    d = np.gradient(X, axis=1) * rate_hz
    dt = 1.0 / rate_hz
    integ = np.concatenate([np.zeros((n, 1, C)), np.cumsum(0.5 * (X[:, 1:] + X[:, :-1]) * dt, axis=1)], axis=1)
    pairs = _quotient_pairs(C)
    I = np.array([i for i, _ in pairs], dtype=int)
    J = np.array([j for _, j in pairs], dtype=int)
    keys = [names[c] for c in range(C)] + [names[c] + "^d" for c in range(C)] + [names[c] + "^i" for c in range(C)]
    quot_keys = [f"{names[i]}{suf}/{names[j]}{suf}" for suf in ("", "^i") for i, j in pairs]
    parts = [X, d, integ]
    if pairs:
        parts += [_safe_div(X[:, :, I], X[:, :, J]), _safe_div(integ[:, :, I], integ[:, :, J])]
    chans = np.concatenate(parts, axis=2)
    fourier_keys = [f"|F{{{names[c]}}}|" for c in range(C)]
    four = np.abs(np.fft.rfft(X, axis=1)) / T
    return names, keys + quot_keys, chans, len(quot_keys), fourier_keys, four, d, integ


def _stats(x, *, entropy=True):
    """(n, T, K) -> dict of (n, K) statistics over axis 1."""
    mean = x.mean(axis=1)
    xc = x - mean[:, None]
    var = np.mean(xc ** 2, axis=1)
    std = np.sqrt(var)
    ok = std > 1e-12
    safe = np.where(ok, std, 1.0)
    xs = np.sort(x, axis=1)
    T = x.shape[1]

    def q(p):  # linear-interpolated percentile on the sorted array
        pos = p * (T - 1)
        lo = int(np.floor(pos))
        hi = min(lo + 1, T - 1)
        return xs[:, lo] + (pos - lo) * (xs[:, hi] - xs[:, lo])

    med = q(0.5)
    ab = np.abs(x)
    amax, amin = ab.max(axis=1), ab.min(axis=1)
    m3 = np.mean(xc ** 3, axis=1)
    m4 = np.mean(xc ** 4, axis=1)
    out = {
        "mean": mean, "std": std, "min": xs[:, 0], "max": xs[:, -1], "median": med,
        "mad": np.median(np.abs(x - med[:, None]), axis=1), "moment2": np.mean(x * x, axis=1),
        "skew": np.where(ok, m3 / safe ** 3, 0.0),
        "kurtosis": np.where(ok, m4 / safe ** 4, 0.0),
        "iqr": q(0.75) - q(0.25),
        "absmax_over_absmin": amax / (amin + 1e-3 * amax + 1e-12),
    }
    if entropy:
        p = np.abs(np.fft.rfft(xc, axis=1)) ** 2
        tot = p.sum(axis=1, keepdims=True)
        p = np.where(tot > 0, p / np.where(tot > 0, tot, 1.0), 1.0 / p.shape[1])
        plogp = np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0)
        out["spectral_entropy"] = -plogp.sum(axis=1) / np.log(p.shape[1])
    return out


def _corr(a, b):
    """Pearson correlation over axis 1 of (n, T, K) arrays, 0 where a channel is constant."""
    ac, bc = a - a.mean(axis=1, keepdims=True), b - b.mean(axis=1, keepdims=True)
    den = np.sqrt(np.sum(ac * ac, axis=1) * np.sum(bc * bc, axis=1))
    return np.where(den > 1e-12, np.sum(ac * bc, axis=1) / np.where(den > 1e-12, den, 1.0), 0.0)


def _var2(X, ridge=1e-6):
    """Least-squares VAR(2) with intercept, per window, batched: (n, 2, C, C) coefficients."""
    n, T, C = X.shape
    Y = X[:, 2:]
    Z = np.concatenate([X[:, 1:-1], X[:, :-2], np.ones((n, T - 2, 1))], axis=2)
    ZtZ = np.einsum("ntk,ntl->nkl", Z, Z)
    scale = np.trace(ZtZ, axis1=1, axis2=2)[:, None, None] / ZtZ.shape[1]
    ZtZ = ZtZ + ridge * scale * np.eye(ZtZ.shape[1])[None]
    ZtY = np.einsum("ntk,ntc->nkc", Z, Y)
    B = np.linalg.solve(ZtZ, ZtY)  # (n, 2C+1, C): Y = Z B
    A1 = np.transpose(B[:, :C], (0, 2, 1))
    A2 = np.transpose(B[:, C:2 * C], (0, 2, 1))
    return np.stack([A1, A2], axis=1)


def _compute(X, rate_hz, want_values=True):
    names, keys, chans, n_quot, fkeys, four, d, integ = _derived(X, rate_hz)
    n, T, C = X.shape
    cols, blocks = [], []
    st = _stats(chans)
    # column order: channel-major, then statistic
    blocks.append(np.stack([st[s_] for s_ in _STATS], axis=2).reshape(n, -1))
    cols += [f"{k}:{s_}" for k in keys for s_ in _STATS]
    if n_quot:
        qa = chans[:, :, chans.shape[2] - n_quot:]
        blocks.append(np.mean(np.abs(qa - qa.mean(axis=1, keepdims=True)), axis=1))
        cols += [f"{k}:mean_abs_dev" for k in keys[len(keys) - n_quot:]]
    fst = _stats(four, entropy=False)
    fstats = [s_ for s_ in _STATS if s_ != "spectral_entropy"]
    blocks.append(np.stack([fst[s_] for s_ in fstats], axis=2).reshape(n, -1))
    cols += [f"{k}:{s_}" for k in fkeys for s_ in fstats]
    srcs = ((X, ""), (d, "^d"), (integ, "^i"), (four, "F"))
    groups = _groups(C)
    sma = []
    for src, suf in srcs:
        absum = np.abs(src).mean(axis=1)  # (n, C): mean over time of |x|, summed per triplet below
        for g in groups:
            cols.append(f"sma({','.join(names[i] for i in g)}){suf}")
            sma.append(absum[:, g].sum(axis=1))
    blocks.append(np.column_stack(sma))
    pa = [(g[a_], g[b_]) for g in groups for a_ in range(len(g)) for b_ in range(a_ + 1, len(g))]
    if pa:
        A_ = np.array([a_ for a_, _ in pa], dtype=int)
        B_ = np.array([b_ for _, b_ in pa], dtype=int)
        for src, suf in srcs:
            cols += [f"corr({names[a_]},{names[b_]}){suf}" for a_, b_ in pa]
            blocks.append(_corr(src[:, :, A_], src[:, :, B_]))
    A = _var2(X)
    blocks.append(A.reshape(n, -1))
    cols += [f"var2:A{lag + 1}[{names[i]},{names[j]}]" for lag in range(2) for i in range(C) for j in range(C)]
    return cols, (np.concatenate(blocks, axis=1) if want_values else None)


def feature_names_out(n_samples: int = 40, n_channels: int = 6) -> np.ndarray:
    """Names of the features :func:`handcrafted_features` makes, in order."""
    cols, _ = _compute(np.zeros((1, n_samples, n_channels)) + np.arange(n_samples)[None, :, None] * 0.1 + 1.0,
                       20.0, want_values=False)
    return np.asarray(cols, dtype=object)


def handcrafted_features(X, *, rate_hz: float = 20.0) -> np.ndarray:
    """Feature matrix of the appendix, shape (n_windows, n_features), all finite.

    Parameters
    ----------
    X : ndarray, shape (n_windows, n_samples, n_channels)
        Windows from P (level frame, m/s² and rad/s).
    rate_hz : float
        Sampling rate of the windows, for derivatives and integrals.
    """
    X = check_windows(X)
    _, F = _compute(X, float(rate_hz))
    return np.nan_to_num(F, nan=0.0, posinf=0.0, neginf=0.0)
