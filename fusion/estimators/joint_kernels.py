"""The numba kernels of the joint filter's recursion (:mod:`fusion.estimators.joint`): the
speed step's pull, the banded forward shift with the switch between the on- and off-route
layers and the relocation in one pass, their adjoint for smoothing, the weighing by a
window's evidence with the marginals a read-out needs. Each works on (cell, speed) arrays
that the caller owns (no array the size of the belief is allocated here); none reads a
module global.

A step touches each state a few times only: the speed step (a matrix product, by the
caller), :func:`_pull_rows` (in place), :func:`_shift_finish` (written once per state,
every term of the motion model at once) and :func:`_weigh_marginals` (read once, written
once). A belief of 460 000 states is 3.7 MB, more than a core's cache, so the passes, not
the arithmetic, set the cost.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _marginals(b, off, F):
    """One pass over the beliefs: the position marginal on the fine cells (the off-route
    layer's coarse cells spread evenly over their ``F`` fine ones), the speed marginal, and
    the masses on and off the route."""
    nc, nv = b.shape
    m = np.zeros(nc)
    v = np.zeros(nv)
    for i in range(nc):
        s = 0.0
        for j in range(nv):
            x = b[i, j]
            s += x
            v[j] += x
        m[i] = s
    on = m.sum()
    tot_off = 0.0
    for c in range(off.shape[0]):
        s = 0.0
        for j in range(nv):
            x = off[c, j]
            s += x
            v[j] += x
        tot_off += s
        for i in range(c * F, (c + 1) * F):
            m[i] += s / F
    return m, v, on, tot_off


@numba.njit(cache=True, nogil=True, inline="always")
def _pulled_bin(k, target, gain, nv):
    """Speed bin ``k`` pulled towards ``target`` (in bins) by ``gain``, clamped to the grid:
    (lower bin, fraction that goes to the bin above)."""
    m = k + gain * (target - k)
    if m < 0.0:
        m = 0.0
    if m > nv - 1:
        m = nv - 1.0
    m0 = int(np.floor(m))
    return m0, m - m0


@numba.njit(cache=True, nogil=True)
def _pull_rows(bt, target, gain, col):
    """In place, per cell of ``bt`` (the belief after the speed step): the pull of each speed
    bin towards the cell's target (in bins; NaN: none), split linearly between the two
    nearest bins (as :func:`_pulled_bin`). ``col`` receives the result's sum over the cells,
    per speed bin.

    A row's bins and fractions are found first, in a loop with no stores to wait on (it
    vectorises), and the mass is moved after: 2.2 -> 1.4 ms for 10^4 cells of 46 bins, with
    the same numbers."""
    nc, nv = bt.shape
    tmp = np.zeros(nv)
    m0s = np.empty(nv, np.int64)
    fs = np.empty(nv)
    for k in range(nv):
        col[k] = 0.0
    for i in range(nc):
        t = target[i]
        if gain > 0.0 and not np.isnan(t):
            for k in range(nv):
                m0s[k], fs[k] = _pulled_bin(k, t, gain, nv)
            for k in range(nv):
                tmp[k] = 0.0
            for k in range(nv):
                c = bt[i, k]
                m0 = m0s[k]
                f = fs[k]
                tmp[m0] += (1.0 - f) * c
                if m0 + 1 < nv:
                    tmp[m0 + 1] += f * c
            for k in range(nv):
                bt[i, k] = tmp[k]
                col[k] += tmp[k]
        else:
            for k in range(nv):
                col[k] += bt[i, k]


@numba.njit(cache=True, nogil=True)
def _gather_shift(src, k0, frac, out):
    """``out[d, k] = (1 - frac[k]) src[d - k0[k], k] + frac[k] src[d - k0[k] - 1, k]``: each
    speed bin's mass moved forward by ``k0 + frac`` cells (split between two cells; what
    passes the last cell leaves), written once per state."""
    nc, nv = src.shape
    for d in range(nc):
        for k in range(nv):
            s = d - k0[k]
            x = 0.0
            if s >= 0:
                x = (1.0 - frac[k]) * src[s, k]
                if s >= 1:
                    x += frac[k] * src[s - 1, k]
            out[d, k] = x


@numba.njit(cache=True, nogil=True)
def _shift_finish(P, col, k0, frac, off_in, F, q_l, q_j, r, scale, out, new_off):
    """The rest of the motion model in one pass over the route's layer: the forward shift of
    ``P`` (as :func:`_gather_shift`; ``col`` its sums per speed bin before the shift), the
    switch with the off-route layer ``off_in`` (already moved, on cells of ``F`` fine ones)::

        on = (1 - q_l) shifted + q_j / F spread(off_in),  new_off = q_l coarse(shifted) + (1 - q_j) off_in

    then the relocation of the route's layer, ``out = (1 - r) on + r (speed marginal of on) / n_cells``,
    everything times ``scale``. ``off_in`` with no rows: no off-route layer."""
    nc, nv = P.shape
    has_off = off_in.shape[0] > 0
    # the shifted layer's sums per speed bin, from col less what drives off the end
    c = np.empty(nv)
    for k in range(nv):
        lost = 0.0
        last = nc - 1 - k0[k]           # the last source row that lands on the route (for 1 - frac)
        for s in range(max(last, 0), nc):
            if s == last:
                lost += frac[k] * P[s, k]
            else:
                lost += P[s, k]
        c[k] = max(col[k] - lost, 0.0)      # (nearly all of it gone: the difference may cancel below 0)
    if has_off:
        for k in range(nv):
            c[k] *= 1.0 - q_l
        for cc in range(off_in.shape[0]):
            for k in range(nv):
                x = off_in[cc, k]
                c[k] += q_j * x
                new_off[cc, k] = (1.0 - q_j) * x * scale
    w_on = (1.0 - r) * scale
    for k in range(nv):
        c[k] *= r * scale / nc
    w_join = q_j / F
    q_ls = q_l * scale
    # the first rows read sources before the route's start (none there); from row
    # max(k0) + 1 on every bin has both of its sources, and the loop has no branch
    d_full = min(nc, k0.max() + 1)
    x = np.empty(nv)
    for d in range(nc):
        if d < d_full:
            for k in range(nv):
                s = d - k0[k]
                y = 0.0
                if s >= 0:
                    y = (1.0 - frac[k]) * P[s, k]
                    if s >= 1:
                        y += frac[k] * P[s - 1, k]
                x[k] = y
        else:
            for k in range(nv):
                s = d - k0[k]
                x[k] = (1.0 - frac[k]) * P[s, k] + frac[k] * P[s - 1, k]
        if has_off:
            cc = d // F
            for k in range(nv):
                new_off[cc, k] += q_ls * x[k]
                out[d, k] = w_on * ((1.0 - q_l) * x[k] + w_join * off_in[cc, k]) + c[k]
        else:
            for k in range(nv):
                out[d, k] = w_on * x[k] + c[k]


@numba.njit(cache=True, nogil=True)
def _weigh_marginals(b, seg, pos_seg, low_seg, cell, lv, out, m, v):
    """``out = b * pos * lv``: ``pos`` of a cell is its segment's ``pos_seg`` (``low_seg``
    in the first ``low_seg.shape[1]`` speed bins) times its ``cell`` likelihood (none when
    ``cell`` is empty). ``m`` receives the sums per cell, ``v`` (added to) per speed bin;
    returns the total."""
    nc, nv = b.shape
    nl = low_seg.shape[1]
    has_cell = cell.shape[0] > 0
    z = 0.0
    for i in range(nc):
        sg = seg[i]
        cl = cell[i] if has_cell else 1.0
        s = 0.0
        for j in range(nl):
            x = b[i, j] * low_seg[sg, j] * cl * lv[j]
            out[i, j] = x
            v[j] += x
            s += x
        p = pos_seg[sg] * cl
        for j in range(nl, nv):
            x = b[i, j] * p * lv[j]
            out[i, j] = x
            v[j] += x
            s += x
        m[i] = s
        z += s
    return z


@numba.njit(cache=True, nogil=True)
def _weigh_off(o, p, lv, out, F, m, v):
    """The off-route layer's :func:`_weigh_marginals`: ``out = o * p * lv`` (one position
    likelihood ``p`` for every cell); each coarse cell's sum is spread evenly over its ``F``
    fine cells of ``m`` (added to), ``v`` added to per speed bin; returns the total."""
    nco, nv = o.shape
    z = 0.0
    for cc in range(nco):
        s = 0.0
        for j in range(nv):
            x = o[cc, j] * p * lv[j]
            out[cc, j] = x
            v[j] += x
            s += x
        for i in range(cc * F, (cc + 1) * F):
            m[i] += s / F
        z += s
    return z


@numba.njit(cache=True, nogil=True)
def _adjoint_shift_kernel(g, k0, frac, target, gain, out):
    """The transpose of the pull (:func:`_pull_rows`) followed by the shift
    (:func:`_gather_shift`); the transpose of the speed step, ``out @ T.T``, is left to the
    caller."""
    nc, nv = g.shape
    h = np.zeros(nv)
    for i in range(nc):
        for m in range(nv):
            d0 = i + k0[m]
            if d0 < nc - 1:
                h[m] = (1.0 - frac[m]) * g[d0, m] + frac[m] * g[d0 + 1, m]
            elif d0 == nc - 1:
                h[m] = (1.0 - frac[m]) * g[d0, m]
            else:
                h[m] = 0.0
        if gain > 0.0 and not np.isnan(target[i]):
            for k in range(nv):
                m0, f = _pulled_bin(k, target[i], gain, nv)
                val = (1.0 - f) * h[m0]
                if m0 + 1 < nv:
                    val += f * h[m0 + 1]
                out[i, k] = val
        else:
            for k in range(nv):
                out[i, k] = h[k]
