"""The numba kernels of the joint filter's recursion (:mod:`fusion.estimators.joint`): the
speed step's pull and the banded forward shift, their adjoint for smoothing, the weighing by a
window's evidence, the switch between the on- and off-route layers, the relocation, and the
marginals a read-out needs. Each works in place on (cell, speed) arrays; none reads a module
global."""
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


@numba.njit(cache=True, nogil=True)
def _weigh(b, pos, pos_low, lv):
    """``b *= pos[:, None] * lv[None, :]`` in place, with ``pos_low[i, j]`` instead of
    ``pos[i]`` in the first ``pos_low.shape[1]`` speed bins; returns the sum."""
    nc, nv = b.shape
    nl = pos_low.shape[1]
    z = 0.0
    for i in range(nc):
        for j in range(nl):
            x = b[i, j] * pos_low[i, j] * lv[j]
            b[i, j] = x
            z += x
        p = pos[i]
        for j in range(nl, nv):
            x = b[i, j] * p * lv[j]
            b[i, j] = x
            z += x
    return z


@numba.njit(cache=True, nogil=True)
def _switch(out, out_off, F, q_l, q_j):
    """The switch between the layers, in place on the fine ``out``; returns the new coarse
    layer: ``out = (1 - q_l) out + q_j / F spread(out_off)``,
    ``off = q_l coarse(out) + (1 - q_j) out_off`` (both from the values before)."""
    nc, nv = out.shape
    new_off = (1.0 - q_j) * out_off
    w = q_j / F
    for i in range(nc):
        c = i // F
        for j in range(nv):
            v = out[i, j]
            new_off[c, j] += q_l * v
            out[i, j] = (1.0 - q_l) * v + w * out_off[c, j]
    return new_off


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


@numba.njit(cache=True, nogil=True, inline="always")
def _shift_row(row, i, k0, frac, out):
    """Add cell ``i``'s speed bins ``row`` into ``out``, each bin ``k`` moved forward by
    ``k0[k] + frac[k]`` cells (split between two cells; what passes the last cell leaves)."""
    nc, nv = out.shape
    for k in range(nv):
        c = row[k]
        if c == 0.0:
            continue
        d0 = i + k0[k]
        if d0 < nc - 1:
            out[d0, k] += (1.0 - frac[k]) * c
            out[d0 + 1, k] += frac[k] * c
        elif d0 == nc - 1:
            out[d0, k] += (1.0 - frac[k]) * c      # the rest drives off the route's end


@numba.njit(cache=True, nogil=True)
def _shift_kernel(bt, k0, frac, target, gain, out):
    """Per cell of ``bt`` (the belief after the speed step, ``b @ T``): the pull of each
    speed bin towards the cell's target (in bins, split linearly between the two nearest
    bins), then the forward shift of each speed bin's mass (split between two cells; what
    passes the last cell leaves). Adds into ``out``."""
    nc, nv = bt.shape
    tmp = np.zeros(nv)
    tmp2 = np.zeros(nv)
    for i in range(nc):
        for k in range(nv):
            tmp[k] = bt[i, k]
        if gain > 0.0 and not np.isnan(target[i]):
            for k in range(nv):
                tmp2[k] = 0.0
            for k in range(nv):
                m0, f = _pulled_bin(k, target[i], gain, nv)
                tmp2[m0] += (1.0 - f) * tmp[k]
                if m0 + 1 < nv:
                    tmp2[m0 + 1] += f * tmp[k]
            for k in range(nv):
                tmp[k] = tmp2[k]
        _shift_row(tmp, i, k0, frac, out)


@numba.njit(cache=True, nogil=True)
def _pull_tables(target, gain, nv):
    """:func:`_pulled_bin` of every cell and speed bin: (lower bins, fractions), shape
    (n_cells, nv) each; a cell without a target keeps its bins."""
    nc = target.size
    m0 = np.empty((nc, nv), np.int64)
    f = np.zeros((nc, nv))
    for i in range(nc):
        for k in range(nv):
            if np.isnan(target[i]):
                m0[i, k] = k
            else:
                m0[i, k], f[i, k] = _pulled_bin(k, target[i], gain, nv)
    return m0, f


@numba.njit(cache=True, nogil=True)
def _shift_pulled(bt, k0, frac, m0, f, out):
    """:func:`_shift_kernel` with the pull read from :func:`_pull_tables`."""
    nc, nv = bt.shape
    tmp = np.zeros(nv)
    for i in range(nc):
        for k in range(nv):
            tmp[k] = 0.0
        for k in range(nv):
            c = bt[i, k]
            j = m0[i, k]
            tmp[j] += (1.0 - f[i, k]) * c
            if j + 1 < nv:
                tmp[j + 1] += f[i, k] * c
        _shift_row(tmp, i, k0, frac, out)


@numba.njit(cache=True, nogil=True)
def _relocate(b, r):
    """``b = (1 - r) b + r * (speed marginal) / n_cells``, in place."""
    if r <= 0.0:
        return
    nc, nv = b.shape
    col = np.zeros(nv)
    for i in range(nc):
        for k in range(nv):
            col[k] += b[i, k]
    for k in range(nv):
        col[k] *= r / nc
    for i in range(nc):
        for k in range(nv):
            b[i, k] = (1.0 - r) * b[i, k] + col[k]


@numba.njit(cache=True, nogil=True)
def _adjoint_shift_kernel(g, k0, frac, target, gain, out):
    """The transpose of :func:`_shift_kernel`; the transpose of the speed step,
    ``out @ T.T``, is left to the caller."""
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
