"""The joint filter against dense matrices built state by state: one step, the forward pass,
the smoother and the fixed lag, with the off-route layer, the profile's pull and its weight."""
import numpy as np
import pytest

from fusion.estimators import JointFilter, JointFilterConfig, JointGrid
from fusion.estimators.joint_speed import speed_step


def _dense_joint_step(b, grid, cfg, dt, lik_seg, z, r):
    """An independent, dense implementation of one joint-filter step (loops over states)."""
    nc, nv = b.shape
    T = speed_step(grid.speeds_mps, cfg, dt)
    out = np.zeros_like(b)
    for i in range(nc):
        for j in range(nv):
            if b[i, j] == 0:
                continue
            for k in range(nv):
                c = grid.speeds_mps[k] * dt / grid.cell_m
                lo = int(np.floor(c))
                for cell, w in ((i + lo, 1 - (c - lo)), (i + lo + 1, c - lo)):
                    if cell < nc:                      # past the end: gone
                        out[cell, k] += b[i, j] * T[j, k] * w
    out = (1 - cfg.relocate_prob) * out + cfg.relocate_prob * out.sum(axis=0, keepdims=True) / nc
    post = out * _segment_evidence(lik_seg, grid, cfg) * _speed_likelihood(z, r, grid, cfg)[None, :]
    return post / post.sum()


def _speed_likelihood(z, r, grid, cfg):
    """The dead-reckoned speed's likelihood over the speed bins, as the module docstring
    writes it (a Gaussian with the floor, and the outliers' uniform tail)."""
    r2 = r ** 2 + cfg.speed_sd_floor ** 2 + cfg.speed_step_mps ** 2 / 12 + 1e-6   # (with the bins' rounding)
    lv = np.exp(-0.5 * (z - grid.speeds_mps) ** 2 / r2) / np.sqrt(2 * np.pi * r2)
    return (1 - cfg.speed_outlier) * lv + cfg.speed_outlier / (grid.speeds_mps[-1] + grid.speeds_mps[1])


def _segment_evidence(lik, grid, cfg):
    """The segmentor's evidence for each (cell, speed) state, state by state: at speed v its
    weight is min(1, v / still_speed_mps)², the rest the segments' mean."""
    nc, nv = grid.centres_m.size, grid.speeds_mps.size
    e = np.empty((nc, nv))
    for i in range(nc):
        for j in range(nv):
            w = 1.0 if cfg.still_speed_mps == 0 else min(1.0, grid.speeds_mps[j] / cfg.still_speed_mps) ** 2
            e[i, j] = lik[grid.segment[i]] ** w * lik.mean() ** (1.0 - w)
    return e


def test_joint_filter_equals_a_dense_implementation():
    rng = np.random.default_rng(4)
    cfg = JointFilterConfig(cell_m=10.0, speed_max_mps=6.0, accel_sd_mps2=0.8, relocate_prob=1e-3, leave_prob=0.0)
    grid = JointGrid.make(320.0, 4, cfg)
    jf = JointFilter(grid, cfg, start="uniform")
    b = jf.belief.copy()
    for step in range(12):
        dt = float(rng.uniform(0.5, 1.5))
        lik = rng.uniform(0.05, 1.0, 4)
        z, r = (0.0 if step % 4 == 0 else float(rng.uniform(0, 6))), float(rng.uniform(0.3, 2))
        b = _dense_joint_step(b, grid, cfg, dt, lik, z, r)
        jf.predict(dt)
        jf.update(lik, z, r)
        np.testing.assert_allclose(jf.belief, b, rtol=1e-9, atol=1e-15)


def _dense_motion(grid, cfg, dt, target=None, weight=1.0, dv=None, dv_sd=0.0):
    """The joint filter's motion model as a dense matrix P[(i, j), (i', k)], built state by
    state with loops (control, speed step, pull to the profile, position shift, relocation).
    The control ``dv`` (m/s): bin j goes to j + dv / step, split between the two nearest bins
    and held at the grid's ends, before the walk (whose core is then ``control_sd_mps2``). The
    pull of a cell with a target t (in bins): bin k goes to (1 - g) k (split between the two
    nearest bins), then each of those up by g t (split again; what passes the top bin stays
    there); a cell whose target is NaN has no pull."""
    nc, nv = grid.centres_m.size, grid.speeds_mps.size
    control = dv is not None and cfg.control_sd_mps2 > 0
    T0 = speed_step(grid.speeds_mps, cfg, dt, control=control, extra_sd=dv_sd)
    gain = weight * (1 - np.exp(-cfg.profile_rate_per_s * dt))

    def split(x):
        x0 = int(np.floor(x))
        return [(min(x0, nv - 1), 1 - (x - x0)), (min(x0 + 1, nv - 1), x - x0)]

    T = np.zeros((nv, nv))
    for j in range(nv):
        for jc, wc in (split(min(max(j + dv / cfg.speed_step_mps, 0.0), nv - 1.0)) if control else [(j, 1.0)]):
            for k in range(nv):
                T[j, k] += wc * T0[jc, k]

    P = np.zeros((nc, nv, nc, nv))
    for i in range(nc):
        for j in range(nv):
            for k in range(nv):
                moves = [(k, 1.0)]
                if target is not None and not np.isnan(target[i]):
                    d = gain * target[i] / cfg.speed_step_mps
                    moves = [(mm, w1 * w2) for kc, w1 in split((1 - gain) * k) for mm, w2 in split(kc + d)]
                for kk, wv in moves:
                    c = grid.speeds_mps[kk] * dt / grid.cell_m
                    lo = int(np.floor(c))
                    for cell, w in ((i + lo, 1 - (c - lo)), (i + lo + 1, c - lo)):
                        if cell < nc:
                            P[i, j, cell, kk] += T[j, k] * wv * w
    P = P.reshape(nc * nv, nc * nv)
    r = cfg.relocate_prob
    R = (1 - r) * np.eye(nc * nv) + r / nc * np.kron(np.ones((nc, nc)), np.eye(nv))
    return P @ R


def _dense_step(grid, cfg, dt, target, F, weight=1.0, dv=None, dv_sd=0.0):
    """One predicted step of both layers as a dense matrix over [route's states, off-route
    states] (the off-route layer on cells of ``F`` fine ones): the motion of each layer (the
    off-route one without the pull), the switch after it, then the relocation of the route's
    layer, as the module docstring says; the route's layer alone where ``leave_prob`` is 0."""
    if cfg.leave_prob == 0:
        return _dense_motion(grid, cfg, dt, target, weight, dv, dv_sd)
    nc, nv = grid.centres_m.size, grid.speeds_mps.size
    ns, nso = nc * nv, (nc // F) * nv
    coarse = grid._replace(cell_m=grid.cell_m * F, centres_m=grid.centres_m[::F] + 0.5 * (F - 1) * grid.cell_m)
    # fine -> coarse sums (A) and coarse -> fine even spread (S), state by state
    A = np.zeros((ns, nso))
    for i in range(nc):
        for j in range(nv):
            A[i * nv + j, (i // F) * nv + j] = 1.0
    S = A.T / F
    P_on = _dense_motion(grid, JointFilterConfig(**{**cfg.__dict__, "relocate_prob": 0.0}), dt, target, weight, dv, dv_sd)
    P_off = _dense_motion(coarse, JointFilterConfig(**{**cfg.__dict__, "relocate_prob": 0.0,
                                                       "profile_rate_per_s": 0.0}), dt, None, 1.0, dv, dv_sd)
    I, Io, Z = np.eye(ns), np.eye(nso), np.zeros((ns, nso))
    rr, q_l, q_j = cfg.relocate_prob, cfg.leave_prob, cfg.join_prob
    R = (1 - rr) * I + rr / nc * np.kron(np.ones((nc, nc)), np.eye(nv))
    return (np.block([[P_on, Z], [Z.T, P_off]])
            @ np.block([[(1 - q_l) * I, q_l * A], [q_j * S, (1 - q_j) * Io]])
            @ np.block([[R, Z], [Z.T, Io]]))


@pytest.mark.parametrize("leave, cell, F, length, n_seg, rate", [
    (0.0, 10.0, 4, 240.0, 3, 0.3), (0.05, 10.0, 4, 240.0, 3, 0.3), (0.05, 5.0, 8, 240.0, 3, 0.3),
    (0.05, 7.0, 6, 240.0, 3, 0.3),
    # one segment of 17 cells (no divisor but 1: off-route cells of one fine cell), and a pull
    # strong enough to translate by two bins and more
    (0.05, 14.0, 1, 238.0, 1, 2.0)])
def test_smoothing_equals_brute_force_forward_backward(leave, cell, F, length, n_seg, rate):
    """Forward pass, smoother and fixed lag against dense matrices; with ``leave`` > 0 the
    state grows by the off-route layer (on cells of ``F`` fine ones: at most 40 m, a divisor
    of the cell count), and the dense model switches layers after the motion, as the module
    docstring says. Most steps carry a control (the dead reckoning's change of speed; one
    beyond the grid's end)."""
    rng = np.random.default_rng(9)
    cfg = JointFilterConfig(cell_m=cell, speed_max_mps=5.0, accel_sd_mps2=0.8, relocate_prob=1e-2,
                            profile_rate_per_s=rate, leave_prob=leave, join_prob=0.2, control_sd_mps2=0.4)
    grid = JointGrid.make(length, n_seg, cfg)
    nc, nv = grid.centres_m.size, grid.speeds_mps.size
    ns = nc * nv
    assert JointFilter(grid, cfg).off_factor == F
    nso = (nc // F) * nv
    target = rng.uniform(0, 5, nc)
    target[[1, 5]] = [np.nan, 5.0]      # a cell with no profile; one at the top speed
    jf = JointFilter(grid, cfg, start="uniform", speed_profile_mps=target, keep_history=True)
    two = leave > 0
    assert not two or jf.off.shape == (nc // F, nv)
    alpha = np.concatenate([jf.belief.ravel(), np.zeros(nso)]) if two else jf.belief.ravel().copy()
    alphas, Ps, es = [], [], []
    for step in range(8):
        dt = float(rng.uniform(0.5, 1.5))
        lik = rng.uniform(0.05, 1.0, n_seg)
        z, r = float(rng.uniform(0, 5)), float(rng.uniform(0.3, 2))
        pw = (1.0, 0.5, 0.25, 0.0)[step % 4]        # the profile's pull weight (on its levels)
        dv = (None, 1.3, -0.6, 0.0, -7.0, 2.45, None, 0.8)[step]
        dv_sd = (0.0, 0.0, 1.25, 0.0, 0.5, 0.0, 0.0, 2.0)[step]     # (on the 0.25 m/s levels)
        jf.predict(dt, pw, dv, dv_sd)
        jf.update(lik, z, r)
        lv = _speed_likelihood(z, r, grid, cfg)
        e = (_segment_evidence(lik, grid, cfg) * lv[None, :]).ravel()
        P = _dense_step(grid, cfg, dt, target, F, pw, dv, dv_sd)
        if two:
            e = np.concatenate([e, (lik.mean() * np.tile(lv, nc // F))])
        alpha = (alpha @ P) * e
        alpha /= alpha.sum()
        np.testing.assert_allclose(jf.belief.ravel(), alpha[:ns], rtol=1e-8, atol=1e-14)   # the forward pass
        if two:
            np.testing.assert_allclose(jf.off.ravel(), alpha[ns:], rtol=1e-8, atol=1e-14)
            assert jf.estimate().on_route_prob == pytest.approx(alpha[:ns].sum(), rel=1e-9)
        alphas.append(alpha); Ps.append(P); es.append(e)
    assert not two or 0.01 < jf.estimate().on_route_prob < 0.999
    beta = np.ones(alpha.size)
    gammas = [None] * 8
    for t in range(7, -1, -1):
        g = alphas[t] * beta
        gammas[t] = g / g.sum()
        if t:
            beta = Ps[t] @ (es[t] * beta)
            beta /= beta.max()

    def mean_s(gam):
        m = gam[:ns].reshape(nc, nv).sum(axis=1)
        if two:
            m = m + np.repeat(gam[ns:].reshape(nc // F, nv).sum(axis=1), F) / F
        return float(m @ grid.centres_m)

    sm = jf.smoothed()
    # state by state (the filter keeps its history in float32, its beliefs speed-major)
    for t, (b_on, b_off) in enumerate(jf.smoothed_beliefs(0)):
        np.testing.assert_allclose(b_on.T.ravel(), gammas[t][:ns], rtol=1e-5, atol=1e-9)
        if two:
            np.testing.assert_allclose(b_off.T.ravel(), gammas[t][ns:], rtol=1e-5, atol=1e-9)
    for t in range(8):
        assert sm[t].s_mean_m == pytest.approx(mean_s(gammas[t]), rel=1e-5)
        assert sm[t].on_route_prob == pytest.approx(gammas[t][:ns].sum(), rel=1e-5)
    # the last smoothed window is the filtered one; a fixed lag of 0 is the filter
    assert sm[-1].s_m == pytest.approx(jf.estimate().s_m, rel=1e-6)
    assert jf.fixed_lag(0).s_m == pytest.approx(jf.estimate().s_m, rel=1e-6)
    assert jf.fixed_lag(3).s_mean_m == pytest.approx(mean_s(gammas[4]), rel=1e-3)


@pytest.mark.parametrize("leave", [0.0, 0.05])
def test_smoothing_with_several_or_no_predictions_between_updates(leave):
    # a gap (two or three steps predicted before the next window's evidence) and two windows'
    # evidence with no step between: the smoother applies the transposes of every step since
    # the window before, or none, against dense matrices (with the off-route layer, on cells
    # of 4 fine ones, or without it)
    rng = np.random.default_rng(5)
    cfg = JointFilterConfig(cell_m=10.0, speed_max_mps=5.0, accel_sd_mps2=0.8, relocate_prob=1e-2,
                            profile_rate_per_s=0.3, leave_prob=leave, join_prob=0.2)
    grid = JointGrid.make(240.0, 3, cfg)
    nc, nv = grid.centres_m.size, grid.speeds_mps.size
    ns, nso = nc * nv, (nc // 4) * nv if leave else 0
    target = rng.uniform(0, 5, nc)
    jf = JointFilter(grid, cfg, start="uniform", speed_profile_mps=target, keep_history=True)
    alpha = np.concatenate([jf.belief.ravel(), np.zeros(nso)])
    alphas, Ps, es = [], [], []
    for n_pred in (1, 2, 0, 1, 3, 0, 1):
        P = np.eye(ns + nso)
        for _ in range(n_pred):
            dt = float(rng.uniform(0.5, 1.5))
            jf.predict(dt)
            P = P @ _dense_step(grid, cfg, dt, target, 4)
        lik, z, r = rng.uniform(0.05, 1.0, 3), float(rng.uniform(0, 5)), float(rng.uniform(0.3, 2))
        jf.update(lik, z, r)
        lv = _speed_likelihood(z, r, grid, cfg)
        e = np.concatenate([(_segment_evidence(lik, grid, cfg) * lv[None, :]).ravel(),
                            np.tile(lik.mean() * lv, nso // nv)])
        alpha = (alpha @ P) * e
        alpha /= alpha.sum()
        np.testing.assert_allclose(jf.belief.ravel(), alpha[:ns], rtol=1e-8, atol=1e-14)
        if leave:
            np.testing.assert_allclose(jf.off.ravel(), alpha[ns:], rtol=1e-8, atol=1e-14)
        alphas.append(alpha); Ps.append(P); es.append(e)
    beta = np.ones(ns + nso)
    gammas = [None] * len(alphas)
    for t in range(len(alphas) - 1, -1, -1):
        g = alphas[t] * beta
        gammas[t] = g / g.sum()
        if t:
            beta = Ps[t] @ (es[t] * beta)
            beta /= beta.max()
    for t, (b_on, b_off) in enumerate(jf.smoothed_beliefs(0)):
        np.testing.assert_allclose(b_on.T.ravel(), gammas[t][:ns], rtol=1e-5, atol=1e-9)
        if leave:
            np.testing.assert_allclose(b_off.T.ravel(), gammas[t][ns:], rtol=1e-5, atol=1e-9)
    assert len(jf.smoothed()) == 7
