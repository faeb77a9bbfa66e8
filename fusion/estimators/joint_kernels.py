"""The numba kernels of the joint filter's recursion (:mod:`fusion.estimators.joint`): the
translation of each cell's speeds towards the route's speed profile, the banded forward
shift with the switch between the on- and off-route layers and the relocation in one pass,
their adjoints for smoothing, and the weighing by a window's evidence with the marginals a
read-out needs. Each works on arrays that the caller owns (no array the size of the belief
is allocated here); none reads a module global.

The beliefs are stored speed-major, shape ``(n_speeds, n_cells)``: row ``k`` is every
cell's mass at speed bin ``k``. The position shift moves a whole row by the same number of
cells, and the evidence weighs a row by one speed likelihood, so both run over contiguous
memory. Stored cell-major, the shift read each state from another row (a gather) and the
pull scattered each cell's speeds (a chain of dependent stores): 10^4 cells of 46 bins took
1.2-1.5 ms for the shift and 0.9-1.3 ms for the pull, against 0.3-0.5 ms for a contiguous
pass (AMD EPYC, one core). The speed step is a matrix product by the caller.
"""
from __future__ import annotations

import numba
import numpy as np

#: the kernels may reorder sums (LLVM's ``reassoc``: a sum over a row vectorises; without it
#: every addition waits for the one before; the weighing of 10^4 cells of 46 bins 0.46 -> 0.21
#: ms) and fuse multiply-adds (``contract``); no flag that assumes away NaN or inf
_FM = {"reassoc", "contract"}


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _marginals(b, off, F):
    """One pass over the beliefs (speed-major; ``off`` on cells of ``F`` fine ones, with no
    columns for none): the position marginal on the fine cells (the off-route layer's coarse
    cells spread evenly over their ``F`` fine ones), the speed marginal, and the masses on and
    off the route."""
    nv, nc = b.shape
    m = np.zeros(nc)
    v = np.zeros(nv)
    for k in range(nv):
        s = 0.0
        for i in range(nc):
            x = b[k, i]
            m[i] += x
            s += x
        v[k] = s
    on = v.sum()
    tot_off = 0.0
    nco = off.shape[1]
    for k in range(off.shape[0] if nco > 0 else 0):
        s = 0.0
        for c in range(nco):
            x = off[k, c]
            s += x
            for i in range(c * F, (c + 1) * F):
                m[i] += x / F
        v[k] += s
        tot_off += s
    return m, v, on, tot_off


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _adjoint_translate(h, n, phi, out):
    """The transpose of :func:`_translate`: ``out[k, i] = (1 - phi[i]) h[min(k + n[i], top), i]
    + phi[i] h[min(k + n[i] + 1, top), i]``."""
    nv, nc = h.shape
    top = nv - 1
    for k in range(nv):
        for i in range(nc):
            a = k + n[i]
            if a > top:
                a = top
            b = k + n[i] + 1
            if b > top:
                b = top
            out[k, i] = (1.0 - phi[i]) * h[a, i] + phi[i] * h[b, i]


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _shift_row(src, k0, f, out):
    """One speed bin's row moved forward by ``k0 + f`` cells (split between two cells; what
    passes the last cell leaves): ``out[d] = (1 - f) src[d - k0] + f src[d - k0 - 1]``."""
    nc = src.shape[0]
    a = 1.0 - f
    for d in range(min(k0, nc)):
        out[d] = 0.0
    if k0 < nc:
        out[k0] = a * src[0]
    for d in range(k0 + 1, nc):
        out[d] = a * src[d - k0] + f * src[d - k0 - 1]


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _gather_shift(src, k0, frac, out):
    """Each speed bin's row of ``src`` moved forward by ``k0[k] + frac[k]`` cells, written
    once per state (:func:`_shift_row`)."""
    for k in range(src.shape[0]):
        _shift_row(src[k], k0[k], frac[k], out[k])


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _translated_row(y, m, n, phi, omphi, over, tmp):
    """Row ``m`` of ``y`` with each cell's speeds moved up by ``n[i] + phi[i]`` bins (split
    linearly between the two nearest; ``omphi = 1 - phi``), into ``tmp``::

        tmp[i] = (1 - phi[i]) y[m - n[i], i] + phi[i] y[m - n[i] - 1, i]

    what passes the top bin stays there (``over``, per cell, is added to the top row)."""
    nv, nc = y.shape
    for i in range(nc):
        src = m - n[i]
        if src >= 1:
            tmp[i] = omphi[i] * y[src, i] + phi[i] * y[src - 1, i]
        elif src == 0:
            tmp[i] = omphi[i] * y[0, i]
        else:
            tmp[i] = 0.0
    if m == nv - 1:
        for i in range(nc):
            tmp[i] += over[i]


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _top_overflow(y, n, phi, over):
    """Per cell, the mass that the translation of :func:`_translated_row` moves past the top bin."""
    nv, nc = y.shape
    top = nv - 1
    for i in range(nc):
        f = phi[i]
        x = 0.0
        for src in range(max(top - n[i], 0), nv):
            if src + n[i] > top:
                x += (1.0 - f) * y[src, i]
            x += f * y[src, i]          # (src + n[i] + 1 > top for every src from there)
        over[i] = x


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _shift_finish(y, n, phi, omphi, k0, f_k, off_in, F, q_l, q_j, r, scale, out, new_off, tmp, over):
    """The motion model after the speed step, in one pass over the route's layer ``y`` (the
    speed step's product, speed-major), row by row:

    - the translation of each cell's speeds towards the route's speed profile
      (:func:`_translated_row`; ``n`` with no cells: none);
    - the forward shift of each speed bin's row by ``k0 + f_k`` cells (:func:`_shift_row`:
      split between two cells; what passes the last cell leaves);
    - the switch with the off-route layer ``off_in`` (already moved, on cells of ``F`` fine
      ones)::

        on = (1 - q_l) shifted + q_j / F spread(off_in),  new_off = q_l coarse(shifted) + (1 - q_j) off_in

    - the relocation of the route's layer, ``out = (1 - r) on + r (speed marginal of on) / n_cells``,

    everything times ``scale``. ``off_in`` with no columns: no off-route layer. ``tmp`` and ``over`` (one value per cell) are
    scratch. ``y`` is read once and ``out`` written once (a belief of 10^4 cells does not stay
    in a core's cache between passes; a row, 80 kB, does)."""
    nv, nc = y.shape
    has_off = off_in.shape[1] > 0
    moved = n.shape[0] > 0
    if moved:
        _top_overflow(y, n, phi, over)
    w_on = (1.0 - r) * scale
    w1 = w_on * (1.0 - q_l)
    wj = w_on * (q_j / F)
    for k in range(nv):
        if moved:
            _translated_row(y, k, n, phi, omphi, over, tmp)
        else:
            tmp[:] = y[k]
        row = out[k]
        _shift_row(tmp, k0[k], f_k[k], row)
        tot = 0.0                       # the shifted row's sum (what stays on the route)
        if has_off:
            # per coarse cell: its fine cells' sum (what leaves) and what joins
            joined = 0.0
            for cc in range(off_in.shape[1]):
                s = 0.0
                for d in range(cc * F, cc * F + F):
                    s += row[d]
                xo = off_in[k, cc]
                new_off[k, cc] = (1.0 - q_j) * xo * scale + q_l * scale * s
                tot += s
                joined += xo
                add = wj * xo
                for d in range(cc * F, cc * F + F):
                    row[d] = w1 * row[d] + add
            ck = ((1.0 - q_l) * tot + q_j * joined) * r * scale / nc
        else:
            for d in range(nc):
                tot += row[d]
            for d in range(nc):
                row[d] = w_on * row[d]
            ck = tot * r * scale / nc
        if ck != 0.0:
            for d in range(nc):
                row[d] += ck


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _weigh_marginals(b, pos, pos_low, lv, out, m, v):
    """``out = b * pos * lv`` (speed-major): every speed bin's row times the cells' position
    likelihood ``pos``, except the first ``pos_low.shape[0]`` bins, whose position likelihood
    is their row of ``pos_low``. ``m`` receives the sums per cell, ``v`` (added to) per speed
    bin; returns the total."""
    nv, nc = b.shape
    nl = pos_low.shape[0]
    for i in range(nc):
        m[i] = 0.0
    z = 0.0
    for j in range(nv):
        p = pos_low[j] if j < nl else pos
        lj = lv[j]
        src = b[j]
        dst = out[j]
        s = 0.0
        for i in range(nc):
            x = src[i] * p[i] * lj
            dst[i] = x
            m[i] += x
            s += x
        v[j] += s
        z += s
    return z


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _weigh_off(o, p, lv, out, F, m, v, tmp):
    """The off-route layer's :func:`_weigh_marginals`: ``out = o * p * lv`` (one position
    likelihood ``p`` for every cell); each coarse cell's sum is spread evenly over its ``F``
    fine cells of ``m`` (added to), ``v`` added to per speed bin; returns the total. ``tmp``
    (one value per coarse cell) is scratch."""
    nv, nco = o.shape
    z = 0.0
    for cc in range(nco):
        tmp[cc] = 0.0
    for j in range(nv):
        w = p * lv[j]
        s = 0.0
        for cc in range(nco):
            x = o[j, cc] * w
            out[j, cc] = x
            tmp[cc] += x
            s += x
        v[j] += s
        z += s
    for cc in range(nco):
        t = tmp[cc] / F
        for i in range(cc * F, cc * F + F):
            m[i] += t
    return z


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _adjoint_shift(g, k0, frac, out):
    """The transpose of :func:`_gather_shift` (speed-major): ``out[k, i] = (1 - frac[k])
    g[k, i + k0[k]] + frac[k] g[k, i + k0[k] + 1]``, nothing from beyond the last cell."""
    nv, nc = g.shape
    for k in range(nv):
        a, f, s0 = 1.0 - frac[k], frac[k], k0[k]
        src = g[k]
        dst = out[k]
        for i in range(nc):
            d0 = i + s0
            if d0 < nc - 1:
                dst[i] = a * src[d0] + f * src[d0 + 1]
            elif d0 == nc - 1:
                dst[i] = a * src[d0]
            else:
                dst[i] = 0.0
