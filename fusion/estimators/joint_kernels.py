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

The kernels run in the beliefs' precision (float64 or float32, ``t = out.dtype.type``):
every constant is cast to it, since one float64 factor makes LLVM widen the whole loop to
double. The forward step's loops (:func:`_shift_row`, :func:`_translated_row`,
:func:`_shift_finish`, the weighing) index views by a loop counter plus a constant, never by
an expression that may be negative (numba wraps negative indices around, and the test that
needs keeps a loop from vectorising); the adjoints, which run once per window in smoothing
only, were left as they were. With both, the motion step's pass over 10^4 cells of 46 speeds
(with the off-route layer and the profile's translation) went from 3.2 ms (double) to
1.5 ms in double and 0.73 ms in single precision.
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
    passes the last cell leaves): ``out[d] = (1 - f) src[d - k0] + f src[d - k0 - 1]``.
    Written on views, so that every index is a loop counter plus a constant: numba wraps a
    negative index around, and an index it cannot prove >= 0 (such as ``d - k0``) keeps the
    loop from vectorising (10^4 cells 13 -> 3 us in double, 9 -> 2 us in single)."""
    t = out.dtype.type                  # the belief's precision (module docstring)
    nc = src.shape[0]
    a = t(1.0) - t(f)
    f = t(f)
    k0 = min(k0, nc)
    head = out[:k0]
    for d in range(head.shape[0]):
        head[d] = 0.0
    if k0 < nc:
        out[k0] = a * src[0]
        dst = out[k0 + 1:]
        for j in range(dst.shape[0]):
            dst[j] = a * src[j + 1] + f * src[j]


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _gather_shift(src, k0, frac, out):
    """Each speed bin's row of ``src`` moved forward by ``k0[k] + frac[k]`` cells, written
    once per state (:func:`_shift_row`)."""
    for k in range(src.shape[0]):
        _shift_row(src[k], k0[k], frac[k], out[k])


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _translated_row(y, m, W, over, tmp):
    """Row ``m`` of ``y`` with each cell's speeds moved up by ``n[i] + phi[i]`` bins (split
    linearly between the two nearest), into ``tmp``::

        tmp[i] = (1 - phi[i]) y[m - n[i], i] + phi[i] y[m - n[i] - 1, i] = sum_s W[s, i] y[m - s, i]

    with the stencil ``W[s, i] = (1 - phi[i]) [n[i] = s] + phi[i] [n[i] = s - 1]``
    (:func:`translation_stencil`): ``max(n) + 2`` passes over contiguous rows, where the
    per-cell gather ``y[m - n[i], i]`` did not vectorise (10^4 cells of 46 bins 0.8-0.9 ms;
    with a stencil of 3 rows, a pull of 0.05 /s over 2 s towards profiles up to 20 m/s, 0.2
    ms; a long step, whose pull reaches the profile, takes as many passes as speed bins). What passes the top bin stays there (``over``, per cell, is
    added to the top row)."""
    nv, nc = y.shape
    for i in range(nc):
        tmp[i] = 0.0
    for s in range(min(W.shape[0], m + 1)):
        w = W[s]
        src = y[m - s]
        for i in range(nc):
            tmp[i] += w[i] * src[i]
    if m == nv - 1:
        for i in range(nc):
            tmp[i] += over[i]


def translation_stencil(n, phi, dtype) -> np.ndarray:
    """:func:`_translated_row`'s weights, shape (max(n) + 2, n_cells)."""
    W = np.zeros((int(n.max()) + 2, n.size), dtype)
    cells = np.arange(n.size)
    W[n, cells] = 1.0 - phi
    W[n + 1, cells] += phi
    return W


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _top_overflow(y, n, phi, over):
    """Per cell, the mass that the translation of :func:`_translated_row` moves past the top bin."""
    t = y.dtype.type
    nv, nc = y.shape
    top = nv - 1
    for i in range(nc):
        f = t(phi[i])
        x = t(0.0)
        for src in range(max(top - n[i], 0), nv):
            if src + n[i] > top:
                x += (t(1.0) - f) * y[src, i]
            x += f * y[src, i]          # (src + n[i] + 1 > top for every src from there)
        over[i] = x


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _shift_finish(y, n, phi, W, k0, f_k, off_in, F, q_l, q_j, r, scale, out, new_off, tmp, over):
    """The motion model after the speed step, in one pass over the route's layer ``y`` (the
    speed step's product, speed-major), row by row:

    - the translation of each cell's speeds towards the route's speed profile
      (:func:`_translated_row`, whose stencil is ``W``; ``n``, ``phi`` give the top bin's
      overflow; ``n`` with no cells: none);
    - the forward shift of each speed bin's row by ``k0 + f_k`` cells (:func:`_shift_row`:
      split between two cells; what passes the last cell leaves);
    - the switch with the off-route layer ``off_in`` (already moved, on cells of ``F`` fine
      ones)::

        on = (1 - q_l) shifted + q_j / F spread(off_in),  new_off = q_l coarse(shifted) + (1 - q_j) off_in

    - the relocation of the route's layer, ``out = (1 - r) on + r (speed marginal of on) / n_cells``,

    everything times ``scale``. ``off_in`` with no columns: no off-route layer. ``tmp`` and ``over`` (one value per cell) are
    scratch. ``y`` is read once and ``out`` written once (a belief of 10^4 cells does not stay
    in a core's cache between passes; a row, 80 kB, does)."""
    t = out.dtype.type
    nv, nc = y.shape
    nco = off_in.shape[1]
    has_off = nco > 0
    moved = n.shape[0] > 0
    if moved:
        _top_overflow(y, n, phi, over)
    w_on = t((1.0 - r) * scale)
    w1 = t((1.0 - r) * scale * (1.0 - q_l))
    wj = t((1.0 - r) * scale * (q_j / F))
    w_keep = t((1.0 - q_j) * scale)     # the off-route layer's share that stays
    w_leave = t(q_l * scale)
    for k in range(nv):
        if moved:
            _translated_row(y, k, W, over, tmp)
            _shift_row(tmp, k0[k], f_k[k], out[k])
        else:
            _shift_row(y[k], k0[k], f_k[k], out[k])
        row = out[k]
        tot = t(0.0)                    # the shifted row's sum (what stays on the route)
        for d in range(nc):
            tot += row[d]
        if has_off:
            # per coarse cell: its fine cells' sum (what leaves) and what joins; on the
            # row seen as (coarse cell, fine cell within it), every index a loop counter
            r2 = row.reshape((nco, F))
            xo_k = off_in[k]
            no_k = new_off[k]
            joined = t(0.0)
            for cc in range(nco):
                joined += xo_k[cc]
            ck = t(((1.0 - q_l) * tot + q_j * joined) * r * scale / nc)
            for cc in range(nco):
                s = t(0.0)
                for j in range(F):
                    s += r2[cc, j]
                xo = xo_k[cc]
                no_k[cc] = w_keep * xo + w_leave * s
                add = wj * xo + ck
                for j in range(F):
                    r2[cc, j] = w1 * r2[cc, j] + add
        else:
            ck = t(tot * r * scale / nc)
            for d in range(nc):
                row[d] = w_on * row[d] + ck


@numba.njit(cache=True, nogil=True, fastmath=_FM)
def _weigh_marginals(b, pos, pos_low, lv, out, m, v):
    """``out = b * pos * lv`` (speed-major): every speed bin's row times the cells' position
    likelihood ``pos``, except the first ``pos_low.shape[0]`` bins, whose position likelihood
    is their row of ``pos_low``. ``m`` receives the sums per cell, ``v`` (added to) per speed
    bin; returns the total."""
    t = out.dtype.type
    nv, nc = b.shape
    nl = pos_low.shape[0]
    for i in range(nc):
        m[i] = 0.0
    z = 0.0
    for j in range(nv):
        p = pos_low[j] if j < nl else pos
        lj = t(lv[j])
        src = b[j]
        dst = out[j]
        s = t(0.0)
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
    t = out.dtype.type
    nv, nco = o.shape
    z = 0.0
    for cc in range(nco):
        tmp[cc] = 0.0
    for j in range(nv):
        w = t(p * lv[j])
        s = t(0.0)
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
