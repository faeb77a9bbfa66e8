"""Smoothing for the joint filter (:mod:`fusion.estimators.joint`): forward-backward on the
same model, over every window kept so far or over the last K (a fixed lag).

The backward message of window ``t - 1`` is the transpose of the steps predicted before
window ``t``'s update (:func:`adjoint_motion`: the relocation's, the switch's between the
layers, the position shifts' (:func:`fusion.estimators.joint_kernels._adjoint_shift`), the
translation's towards the speed profile (``_adjoint_translate``) and the speed step's, in
that order) applied to window ``t``'s evidence times its message; the smoothed belief is the
filtered one times the backward message (Rabiner 1989, eq. 27, with the scaling of eq. 91:
each message is divided by its largest value). The off-route layer enters both passes the
same way. Each window's filtered belief, its motion models and its evidence come from the
filter's history (``JointFilter(..., keep_history=True)``).
"""
from __future__ import annotations

import numpy as np

from .joint_kernels import _adjoint_shift, _adjoint_translate

__all__ = ["smoothed_beliefs", "adjoint_motion"]


def smoothed_beliefs(jf, first: int) -> list[tuple]:
    """(on-route, off-route or None) smoothed beliefs of the windows ``first..`` of the
    :class:`fusion.estimators.joint.JointFilter` ``jf``'s history, speed-major as the
    filter keeps them, each pair normalised together."""
    hist = jf.history
    n = len(hist)
    if n == 0:
        return []
    beta = np.ones(hist[-1][0].shape)
    beta_off = np.ones(hist[-1][4].shape) if hist[-1][4] is not None else None
    out = [None] * (n - first)
    for t in range(n - 1, first - 1, -1):
        alpha = hist[t][0].astype(float)
        gam = alpha * beta
        tot = gam.sum()
        gam_off = None
        if beta_off is not None:
            gam_off = hist[t][4].astype(float) * beta_off
            tot += gam_off.sum()
            gam_off /= tot
        out[t - first] = (gam / tot, gam_off)
        if t == first:
            break
        # beta_{t-1} = the adjoint of window t's motion (the steps predicted before its
        # update, none or several) applied to (its evidence x beta_t)
        motions, (pos, pos_low), lv = hist[t][1], hist[t][2], hist[t][3]
        nl = pos_low.shape[0]
        g = beta * pos[None, :] * lv[:, None]
        g[:nl] = beta[:nl] * pos_low * lv[:nl, None]
        beta = g
        if beta_off is not None:
            beta_off = beta_off * (hist[t][5] * lv)[:, None]
        for mo in reversed(motions):
            beta, beta_off = adjoint_motion(jf, mo, beta, beta_off)
        scale = beta.max() if beta_off is None else max(beta.max(), beta_off.max())
        beta /= scale
        if beta_off is not None:
            beta_off /= scale
    return out


def adjoint_motion(jf, mo, g: np.ndarray, g_off: np.ndarray | None):
    """The transpose of one predicted step of ``jf`` (:meth:`fusion.estimators.joint.JointFilter.predict`,
    its motion model ``mo``) applied to the messages ``g`` (route's layer, speed-major) and
    ``g_off`` (off-route layer, or None): the relocation's, the switch's, the shifts', the
    translation's and the speed step's, in that order."""
    cfg = jf.cfg
    r = cfg.relocate_prob
    if r > 0:
        g = (1.0 - r) * g + r * g.mean(axis=1, keepdims=True)
    if g_off is not None:
        # the transposes of the switch: a fine cell's leaving mass went to its coarse cell
        # (its message is that cell's), a coarse cell's joining mass went evenly to its
        # fine cells (its message is their mean)
        F = jf.off_factor
        q_l, q_j = cfg.leave_prob, cfg.join_prob
        g, g_off = ((1.0 - q_l) * g + q_l * np.repeat(g_off, F, axis=1),
                    (q_j / F) * _coarse(g, F) + (1.0 - q_j) * g_off)
        u = np.empty_like(g_off)
        _adjoint_shift(g_off, mo.k0_off, mo.frac_off, u)
        g_off = mo.T @ u
    u = np.empty_like(g)
    _adjoint_shift(g, mo.k0, mo.frac, u)
    if mo.n is not None:
        h, u = u, np.empty_like(u)
        _adjoint_translate(h, mo.n, mo.phi, u)
    out = mo.M @ u
    if mo.free is not None:
        out[:, mo.free] = mo.T @ u[:, mo.free]
    return out, g_off


def _coarse(b: np.ndarray, F: int) -> np.ndarray:
    """Sums over groups of ``F`` consecutive cells, speed-major: shape (nv, n) -> (nv, n / F)."""
    return b.reshape(b.shape[0], b.shape[1] // F, F).sum(axis=2) if F > 1 else b
