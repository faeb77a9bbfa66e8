"""The joint filter over fine cells and speed on its own (fusion.estimators.joint and its
speed model, fusion.estimators.joint_speed): against brute force and dense matrices."""
from dataclasses import replace

import numpy as np
import pytest

from fusion.estimators import JointFilter, JointFilterConfig, JointGrid, speed_transition
from fusion.estimators.joint_speed import speed_step


def test_speed_transition_rows_and_limits():
    v = np.arange(0.0, 11.0)
    T = speed_transition(v, 0.7)
    np.testing.assert_allclose(T.sum(axis=1), 1.0)
    np.testing.assert_allclose(speed_transition(v, 0.0), np.eye(v.size))
    # away from the edges, one bin of a Gaussian of sd 0.7: P(|step| < 0.5) = 2 Phi(0.5/0.7) - 1
    from scipy.stats import norm

    assert T[5, 5] == pytest.approx(2 * norm.cdf(0.5 / 0.7) - 1, rel=1e-9)


def test_joint_filter_moves_mass_at_the_speed():
    # closed form: all mass in the first cell at exactly 10 m/s, no speed noise, dt = 1 s:
    # after k steps the mass sits k * 10 m further (cells of 5 m)
    grid = JointGrid.make(400.0, 10, JointFilterConfig(cell_m=5.0))
    jf = JointFilter(grid, JointFilterConfig(cell_m=5.0, accel_sd_mps2=1e-9, accel_tail_prob=0.0, relocate_prob=0.0, leave_prob=0.0))
    jf.belief[:] = 0.0
    jf.belief[0, 10] = 1.0
    for k in range(1, 6):
        jf.predict(1.0)
        m = jf.position_marginal()
        assert m[2 * k] == pytest.approx(1.0)
    # a fractional shift splits the mass between the two nearest cells
    jf.predict(0.25)                        # 2.5 m = half a cell
    m = jf.position_marginal()
    np.testing.assert_allclose(m[10:12], [0.5, 0.5])
    # past the route's end the mass leaves; a vehicle stopped in the last cell stays
    for _ in range(100):
        jf.predict(1.0)
    assert jf.position_marginal().sum() < 1e-9
    jf.belief[:] = 0.0
    jf.belief[-1, 0] = 1.0
    jf.predict(1.0)
    assert jf.position_marginal()[-1] == pytest.approx(1.0)


def test_no_dead_reckoned_speed_leaves_the_speed_as_it_was():
    # update(..., v_meas=None): no word on the speed. With a segment likelihood that is the
    # same everywhere, the belief after the update is the predicted one; a reading with a wide
    # sd is not neutral (it leans towards its value)
    cfg = JointFilterConfig(cell_m=10.0)
    grid = JointGrid.make(2000.0, 10, cfg)
    jf = JointFilter(grid, cfg, speed_profile_mps=np.full(grid.centres_m.size, 12.0))
    for _ in range(5):
        jf.predict(1.0)
    before = jf.belief.copy()
    jf.update(np.ones(10), None, None)
    after = jf.belief
    np.testing.assert_allclose(after / after.sum(), before / before.sum(), rtol=1e-9, atol=1e-15)
    v_before = jf.estimate().speed_mps
    jf.update(np.ones(10), 0.0, 30.0)
    assert jf.estimate().speed_mps < v_before - 0.01


def test_the_shift_spreads_the_belief_by_its_numerical_diffusion():
    # the two-cell split is a binomial walk: k windows at a fraction f of a cell add k f (1 - f)
    # cell² of variance that the model (no speed noise) does not have; finer cells, less
    # (fusion.tuning.CELL_SIZES)
    var = {}
    for cell in (10.0, 5.0):
        cfg = JointFilterConfig(cell_m=cell, accel_sd_mps2=1e-9, accel_tail_prob=0.0, relocate_prob=0.0, leave_prob=0.0)
        grid = JointGrid.make(2000.0, 10, cfg)
        jf = JointFilter(grid, cfg)
        jf.belief[:] = 0.0
        jf.belief[0, 4] = 1.0                 # 4 m/s: 8 m per 2 s window
        for _ in range(20):
            jf.predict(2.0)
        est = jf.estimate()
        f = (8.0 / grid.cell_m) % 1.0
        assert est.s_mean_m == pytest.approx(0.5 * grid.cell_m + 20 * 8.0, abs=1e-6)
        var[cell] = est.s_sd_m ** 2 - grid.cell_m ** 2 / 12.0
        assert var[cell] == pytest.approx(20 * f * (1 - f) * grid.cell_m ** 2, rel=1e-6)
    assert var[5.0] < 0.5 * var[10.0]


def test_relocation_lets_sure_far_evidence_move_a_belief_that_cannot_travel():
    # a vehicle believed standing at the start, the segmentor sure, window after window, of
    # the last segment 900 m away, the dead reckoning saying 0 m/s: only the relocation can
    # move the belief there (at 1e-6 per window, in a handful of windows); without it, never
    out = {}
    for r in (1e-6, 0.0):
        cfg = JointFilterConfig(cell_m=10.0, speed_max_mps=15.0, relocate_prob=r, leave_prob=0.0,
                                still_speed_mps=0.0)
        grid = JointGrid.make(1000.0, 10, cfg)
        jf = JointFilter(grid, cfg)
        far = np.full(10, 0.1 / 9)
        far[9] = 0.9
        seg9 = []
        for _ in range(12):
            jf.predict(2.0)
            jf.update(far, 0.0, 0.2)
            seg9.append(float(jf.position_marginal()[grid.segment == 9].sum()))
        out[r] = seg9
    assert out[1e-6][-1] > 0.99 and out[1e-6][0] < 0.01
    assert 2 <= int(np.argmax(np.array(out[1e-6]) > 0.5)) <= 8
    assert max(out[0.0]) < 1e-12


def test_the_start_takes_the_training_drives_speed_there():
    # a vehicle standing at the start, the dead reckoning not yet knowing its speed (sd 15
    # m/s, as before the first stop is seen) and the segmentor silent: with any speed up to
    # 30 m/s alike, the belief runs ahead; with the start's speeds of the training drives
    # (half of their windows there standing, the others at 6 m/s, so a typical speed of 3 m/s
    # there; a cap of 1.5 x 6 + 2 = 11 m/s) it stays nearer the start
    from fusion.speed_profile import START_SPEED_SD_MPS, START_TAIL, SpeedProfile

    cfg = JointFilterConfig(cell_m=5.0, leave_prob=0.0)
    grid = JointGrid.make(2000.0, 20, cfg)
    prof = SpeedProfile(10.0, np.r_[3.0, np.full(199, 6.0)], np.r_[0.5, np.zeros(199)], np.ones(200), 5.0)
    pmf = prof.start_speed_pmf(grid.speeds_mps)
    v = grid.speeds_mps
    near = np.exp(-0.5 * ((v - 6.0) / START_SPEED_SD_MPS) ** 2) * (v <= 11.0)
    want = 0.5 * ((1 - START_TAIL) * near / near.sum() + START_TAIL * (v <= 11.0) / 12)
    want[0] += 0.5
    np.testing.assert_allclose(pmf, want, rtol=1e-12)
    assert pmf.sum() == pytest.approx(1.0) and np.all(pmf[v > 11.0 + 1e-9] == 0.0)
    assert pmf[6] == pmf[1:].max() and pmf[1:] @ v[1:] / pmf[1:].sum() == pytest.approx(6.0, abs=0.6)
    # training drives that begin at 20 m/s: their start prior sits there (sd half of it)
    fast = SpeedProfile(10.0, np.full(200, 20.0), np.zeros(200), np.ones(200), 20.0).start_speed_pmf(v)
    assert 0.05 < fast[0] < 0.07 and int(np.argmax(fast[1:])) + 1 == 20
    means = []
    for start_pmf in (None, pmf):
        jf = JointFilter(grid, cfg, start_speed_pmf=start_pmf)
        v0 = jf.belief.sum(axis=0)
        if start_pmf is not None:
            np.testing.assert_allclose(v0, pmf)
        for w in range(3):
            jf.predict(2.0)
            jf.update(np.full(20, 1.0 / 20), 0.0, 15.0, window=w)
        means.append(jf.estimate().s_mean_m)
    assert means[1] < means[0] - 10.0, means        # (measured 50.8 and 27.7 m after three windows)
    with pytest.raises(ValueError, match="speed distribution"):
        JointFilter(grid, cfg, start_speed_pmf=np.zeros(grid.speeds_mps.size))


def test_the_start_is_where_the_training_drives_began():
    # the training drives' first labels (learned by learn_speed_profile, kept in the model)
    # place a vehicle standing at the start: with the route's first 20 m alike it was believed
    # 10 m ahead, window after window, until it moved
    from fusion.speed_profile import SpeedProfile, learn_speed_profile

    # three drives of 4 windows, 2 s apart: they begin at 1, 3 and 2 m and drive at 10 m/s
    t = np.tile(np.arange(4) * 2.0, 3)
    s = np.concatenate([b + 20.0 * np.arange(4) for b in (1.0, 3.0, 2.0)])
    prof = learn_speed_profile(s, t, [4, 4, 4], 500.0)
    np.testing.assert_allclose(prof.start_m, [1.0, 3.0, 2.0])
    back = SpeedProfile.from_dict(prof.to_dict(), 500.0, "m.json")
    np.testing.assert_allclose(back.start_m, prof.start_m)
    old = {k: v for k, v in prof.to_dict().items() if k != "start_m"}
    assert SpeedProfile.from_dict(old, 500.0, "m.json").start_position_pmf(np.arange(5.0), 1.0) is None
    with pytest.raises(ValueError, match="start positions"):
        SpeedProfile.from_dict({**prof.to_dict(), "start_m": [1.0, 900.0]}, 500.0, "m.json")
    cfg = JointFilterConfig(cell_m=5.0, leave_prob=0.0)
    grid = JointGrid.make(2000.0, 20, cfg)
    pmf = prof.start_position_pmf(grid.centres_m, grid.cell_m)
    assert pmf.sum() == pytest.approx(1.0)
    # a mixture of N(1-3 m, 5²) censored at 0, on 5 m cells, and one part in four the first 20 m alike
    assert pmf[:2].sum() > 0.8 and 3.0 < pmf @ grid.centres_m < 8.0
    # on 10 m cells, what lies before the route's start stays in the first cell: the mean sits
    # near that cell's centre (5 m), not a cell ahead (9.0 m, and 0.64 in the first cell, when
    # the mass below 0 m had been spread over all the cells and the sd had been the cell's)
    coarse = JointGrid.make(2000.0, 20, JointFilterConfig(cell_m=10.0, leave_prob=0.0))
    pc = prof._replace(start_m=np.array([0.3, 0.0, 0.5, 0.2])).start_position_pmf(coarse.centres_m, 10.0)
    assert pc.sum() == pytest.approx(1.0) and pc[0] > 0.85 and pc @ coarse.centres_m < 6.5
    # and what lies past the route's end stays in the last cell; one cell holds it all
    end = prof._replace(start_m=np.array([1995.0, 2000.0])).start_position_pmf(coarse.centres_m, 10.0)
    assert end[-1] > 0.6 and end[-2] < 0.3 and end.sum() == pytest.approx(1.0)
    one = prof.start_position_pmf(np.array([5.0]), 10.0)
    np.testing.assert_allclose(one, [1.0])
    assert np.all(pmf[grid.centres_m > 40.0] < 1e-3)
    # one drive that began far along (off the route at first, a late fix) weighs its own share
    odd = prof._replace(start_m=np.array([0.0, 2.0, 1.0, 3.0, 900.0])).start_position_pmf(grid.centres_m, 5.0)
    assert odd[grid.centres_m < 30.0].sum() > 0.75 and odd[np.abs(grid.centres_m - 900.0) < 20.0].sum() > 0.1
    with pytest.raises(ValueError, match="window counts"):
        learn_speed_profile(s, t, [4, 4, 3], 500.0)
    with pytest.raises(ValueError, match="malformed"):
        SpeedProfile.from_dict({**prof.to_dict(), "start_m": [True, 2.0]}, 500.0, "m.json")
    means = []
    for start_pos in (None, pmf):
        jf = JointFilter(grid, cfg, start_position_pmf=start_pos)
        for w in range(5):                  # standing: the dead reckoning says 0 +- 0.2 m/s
            jf.predict(2.0)
            jf.update(np.full(20, 1.0 / 20), 0.0, 0.2, window=w)
        means.append(jf.estimate().s_mean_m)
    # (measured 12.0 and 8.3 m: the speed before any evidence, anything up to 30 m/s here, moves
    # both forward in the first step)
    assert means[0] > 10.0 and means[1] < means[0] - 3.0, means
    with pytest.raises(ValueError, match="position distribution"):
        JointFilter(grid, cfg, start_position_pmf=np.zeros(grid.centres_m.size))
    with pytest.raises(ValueError, match="goes with start='start'"):
        JointFilter(grid, cfg, start="uniform", start_position_pmf=pmf)


def test_the_speeds_random_walk_has_a_wide_part_for_hard_stops():
    # a stop at 3 m/s² (6 m/s in a 2 s window) is beyond 5 sigma of the 0.5 m/s² walk alone;
    # the wide part (3 %, 3 m/s²) keeps it within reach, and tail share 0 is the walk alone
    cfg = JointFilterConfig(leave_prob=0.0)
    assert (cfg.accel_sd_mps2, cfg.accel_tail_sd_mps2, cfg.accel_tail_prob) == (0.5, 3.0, 0.03)
    grid = JointGrid.make(400.0, 4, cfg)
    dt = 2.0
    jf = JointFilter(grid, cfg, start="uniform")
    jf.belief = np.outer(np.ones(grid.centres_m.size), np.eye(grid.speeds_mps.size)[14])
    jf.predict(dt)
    p = jf.belief.sum(axis=0) / jf.belief.sum()
    # the mixture: the walk's banded matrix and the share accel_tail_prob of the wider one
    T = speed_step(grid.speeds_mps, cfg, dt)
    np.testing.assert_allclose(T, 0.97 * speed_transition(grid.speeds_mps, 1.0)
                               + 0.03 * speed_transition(grid.speeds_mps, 6.0), rtol=1e-12)
    assert p[8] > 1e-3 and p[8] == pytest.approx(T[14, 8], rel=0.05)
    alone = JointFilter(grid, replace(cfg, accel_tail_prob=0.0), start="uniform")
    alone.belief = np.outer(np.ones(grid.centres_m.size), np.eye(grid.speeds_mps.size)[14])
    alone.predict(dt)
    q = alone.belief.sum(axis=0) / alone.belief.sum()
    assert q[8] < 1e-6 and q[14] > p[14]
    with pytest.raises(ValueError, match=r"accel_tail_prob must be in \[0, 1\)"):
        JointFilterConfig(accel_tail_prob=1.0)


def test_the_dead_reckonings_change_of_speed_drives_the_speed():
    # a control dv moves every speed bin by dv before the walk, whose core is then
    # control_sd_mps2 with control_wide_prob of control_wide_sd_mps2 (and the wide part):
    # a belief at 14 m/s told of a change of -3.4 m/s lies at 10.6 m/s, its spread that of
    # the control's walk; control_sd_mps2 = 0, or no dv, is the plain walk
    from fusion.estimators.joint_speed import speed_shift

    cfg = JointFilterConfig(leave_prob=0.0, accel_tail_prob=0.0)
    assert (cfg.control_sd_mps2, cfg.control_wide_prob, cfg.control_wide_sd_mps2) == (0.15, 0.1, 0.75)
    grid = JointGrid.make(400.0, 4, cfg)
    v, dt = grid.speeds_mps, 2.0

    def speed_pmf(c, dv):
        jf = JointFilter(grid, c, start="uniform")
        jf.belief = np.outer(np.eye(grid.centres_m.size)[0], np.eye(v.size)[14])   # (none leaves the route)
        jf.predict(dt, 1.0, dv)
        return jf.belief.sum(axis=0) / jf.belief.sum()

    p = speed_pmf(cfg, -3.4)
    assert p @ v == pytest.approx(10.6, abs=1e-6)
    T = speed_step(v, cfg, dt, control=True)
    np.testing.assert_allclose(T, 0.9 * speed_transition(v, 0.3) + 0.1 * speed_transition(v, 1.5), rtol=1e-12)
    np.testing.assert_allclose(p, (speed_shift(v.size, -3.4) @ T)[14], rtol=1e-9, atol=1e-15)
    var = p @ (v - 10.6) ** 2
    # the split between bins 10 and 11 (0.24 bin²) and the walk's (0.9 x 0.09 + 0.1 x 2.25)
    assert var == pytest.approx(0.24 + 0.9 * 0.3 ** 2 + 0.1 * 1.5 ** 2, abs=0.05)
    # a control whose change may be a correction (dv_sd, m/s over the step) widens the core
    np.testing.assert_allclose(speed_step(v, cfg, dt, control=True, extra_sd=0.4),
                               0.9 * speed_transition(v, 0.5) + 0.1 * speed_transition(v, 1.5), rtol=1e-12)
    jf = JointFilter(grid, cfg, start="uniform")
    jf.belief = np.outer(np.eye(grid.centres_m.size)[0], np.eye(v.size)[14])
    jf.predict(dt, 1.0, -3.4, 0.4)
    wide = jf.belief.sum(axis=0) / jf.belief.sum()
    assert wide @ v == pytest.approx(10.6, abs=1e-6) and wide @ (v - 10.6) ** 2 > var + 0.1
    plain = speed_pmf(cfg, None)
    np.testing.assert_allclose(plain, speed_pmf(replace(cfg, control_sd_mps2=0.0), -3.4), rtol=1e-12)
    assert plain @ v == pytest.approx(14.0, abs=1e-6)
    # changes beyond the grid's ends are held there
    assert speed_pmf(cfg, -30.0) @ v < 0.6 and speed_pmf(cfg, 60.0) @ v > v[-1] - 0.6
    with pytest.raises(ValueError, match="change of speed must be finite"):
        JointFilter(grid, cfg, start="uniform").predict(dt, 1.0, float("nan"))
    with pytest.raises(ValueError, match="change of speed's sd must be finite"):
        JointFilter(grid, cfg, start="uniform").predict(dt, 1.0, 0.5, -1.0)
    with pytest.raises(ValueError, match=r"control_wide_prob must be in \[0, 1\)"):
        JointFilterConfig(control_wide_prob=1.0)
    with pytest.raises(ValueError, match="control_sd_mps2 must lie in"):
        JointFilterConfig(control_sd_mps2=-1.0)


def test_the_profiles_pull_is_weighted_by_what_the_dead_reckoning_does_not_know():
    # a weight w scales the pull's gain: the filter then equals one whose rate gives that
    # gain at full weight; weight 0 is the filter without a profile. The fuser's weight:
    # r² / (r² + t²) of the dead-reckoned speed's sd r, and the full pull when t = 0
    from fusion.estimators.joint_speed import PULL_LEVELS, pull_weight

    rng = np.random.default_rng(5)
    cfg = JointFilterConfig(cell_m=10.0, speed_max_mps=6.0, accel_sd_mps2=0.8, profile_rate_per_s=0.4,
                            leave_prob=0.05, join_prob=0.2)
    grid = JointGrid.make(240.0, 3, cfg)
    target = rng.uniform(0, 6, grid.centres_m.size)
    dt, w = 1.0, 0.5
    eff = replace(cfg, profile_rate_per_s=-np.log(1 - w * (1 - np.exp(-cfg.profile_rate_per_s * dt))) / dt)
    weighted, same = (JointFilter(grid, c, start="uniform", speed_profile_mps=target) for c in (cfg, eff))
    zero, none = (JointFilter(grid, cfg, start="uniform", speed_profile_mps=p) for p in (target, None))
    for step in range(6):
        lik, z = rng.uniform(0.05, 1.0, 3), float(rng.uniform(0, 6))
        for f, pw in ((weighted, w), (same, 1.0), (zero, 0.0), (none, 1.0)):
            f.predict(dt, pw)
            f.update(lik, z, 1.0)
        np.testing.assert_allclose(weighted.belief, same.belief, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(zero.belief, none.belief, rtol=1e-9, atol=1e-15)
    assert not np.allclose(weighted.belief, none.belief, atol=1e-6)
    # the weight is rounded to PULL_LEVELS levels (a drive keeps a few motion models)
    weighted.predict(dt, w + 0.2 / PULL_LEVELS)
    same.predict(dt, 1.0)
    np.testing.assert_allclose(weighted.belief, same.belief, rtol=1e-9, atol=1e-15)
    with pytest.raises(ValueError, match=r"pull weight must be in \[0, 1\]"):
        weighted.predict(dt, 1.5)
    assert pull_weight(3.0, 0.0) == 1.0 and pull_weight(0.0, 8.0) == 0.0
    assert pull_weight(1.0, 8.0) == pytest.approx(1 / 65) and pull_weight(8.0, 8.0) == pytest.approx(0.5)
    assert pull_weight(30.0, 8.0) > 0.9        # the front end's "speed unknown"
    with pytest.raises(ValueError, match="profile_trust_sd_mps must be >= 0"):
        JointFilterConfig(profile_trust_sd_mps=-1.0)


def test_segment_evidence_is_not_heard_at_a_standstill():
    # a long stop at 300 m where the segmentor says "segment 0" window after window (the
    # engine's shake, which a segmentor trained on drives that start standing calls the
    # first segment): the belief stays at the stop; counted at every speed, it jumps back
    cfg = JointFilterConfig(cell_m=10.0, speed_max_mps=15.0, relocate_prob=1e-4, leave_prob=0.0)
    grid = JointGrid.make(1000.0, 10, cfg)
    says_first = np.full(10, 0.02)
    says_first[0] = 0.82
    where = {}
    for still in (3.0, 0.0):
        c = JointFilterConfig(**{**cfg.__dict__, "still_speed_mps": still})
        jf = JointFilter(grid, c)
        for k in range(30):                                  # 300 m at 10 m/s, flat evidence
            jf.predict(1.0)
            jf.update(np.ones(10), 10.0, 0.5)
        for v in np.linspace(9.0, 0.0, 10):                  # braking at 1 m/s², 45 m
            jf.predict(1.0)
            jf.update(np.ones(10), float(v), 0.3)
        for _ in range(30):                                  # standing, the segmentor says 0
            jf.predict(1.0)
            jf.update(says_first, 0.0, 0.05)
        where[still] = jf.estimate().s_m
    assert where[3.0] == pytest.approx(355.0, abs=25.0)
    assert where[0.0] < 100.0
    # moving, the same windows are heard: driving at 10 m/s with the segmentor saying a segment
    # ahead pulls the belief there
    jf = JointFilter(grid, cfg)
    ahead = np.full(10, 0.02)
    ahead[6] = 0.82
    for _ in range(60):
        jf.predict(1.0)
        jf.update(ahead, 10.0, 0.5)
    assert grid.segment[np.argmax(jf.position_marginal())] == 6
    with pytest.raises(ValueError, match="still_speed_mps"):
        JointFilterConfig(still_speed_mps=-1.0)


@pytest.mark.parametrize("precision", ["double", "single"])
def test_joint_filter_is_numerically_safe(precision):
    cfg = JointFilterConfig(cell_m=10.0, speed_max_mps=5.0, precision=precision)
    grid = JointGrid.make(200.0, 2, cfg)
    jf = JointFilter(grid, cfg)
    assert jf.dtype == (np.float32 if precision == "single" else np.float64)
    # tiny and lopsided evidence, again and again: scaled, no underflow (a likelihood of
    # 1e-300 is also 1e-300 of the other segment's: the belief goes back and forth)
    liks = np.array([[1e-300, 1e-300], [1e-300, 1.0], [1.0, 1e-300]])
    cell = np.full(grid.centres_m.size, 1e-200)
    on = []
    for k in range(20_000):
        jf.predict(1.0)
        jf.update(liks[k % 3], 3.0, 1.0, cell_likelihood=cell if k % 7 == 0 else None)
        on.append(jf.estimate().on_route_prob)
    assert np.isfinite(jf.belief).all() and np.isfinite(jf.off).all()
    # a cell ratio of 1e-200 against off the route sends the belief off it; between such
    # windows it comes back in part (join_prob 0.05 a window: measured 0.16 at most)
    assert min(on[k] for k in range(0, 20_000, 7)) < 1e-3 and max(on) > 0.1
    assert jf.belief.sum() + jf.off.sum() == pytest.approx(1.0)
    assert jf.log_evidence < -1e6
    with pytest.raises(ValueError, match=r"NaN, inf or negative values at window 7"):
        jf.update(np.array([np.nan, 1.0]), 3.0, 1.0, window=7)
    with pytest.raises(ValueError, match=r"speed is not finite .* at window 8"):
        jf.update(np.ones(2), np.nan, 1.0, window=8)


def test_single_precision_reads_out_as_double_does(rng):
    # the same windows through a filter in double and in single precision: the read-outs,
    # the evidence and the smoothed estimates agree to parts per million of the route (with
    # the profile's pull, the off-route layer, a cell likelihood, stops and a far jump)
    cfg = JointFilterConfig(cell_m=5.0, leave_prob=1e-2, relocate_prob=1e-4)
    grid = JointGrid.make(3000.0, 15, cfg)
    nc = grid.centres_m.size
    profile = 10.0 + 5.0 * np.sin(grid.centres_m / 300.0)
    profile[100:120] = np.nan
    out = {}
    for precision in ("double", "single"):
        jf = JointFilter(grid, JointFilterConfig(**{**cfg.__dict__, "precision": precision}),
                         speed_profile_mps=profile, keep_history=True)
        r = np.random.default_rng(5)
        rows = []
        for k in range(80):
            jf.predict(2.0)
            lik = r.uniform(0.05, 1.0, 15)
            lik[min(k // 5, 14)] += 2.0 if k < 60 else 0.0
            if k >= 60:
                lik[12] += 5.0          # sure evidence far along: a jump by relocation
            v = 0.0 if 20 <= k < 26 else 10.0 + r.normal()
            cell = r.uniform(0.5, 2.0, nc) if k % 3 == 0 else None
            lz = jf.update(lik, v, 0.5 if v == 0.0 else 1.5, cell_likelihood=cell)
            e = jf.estimate()
            rows.append((e.s_m, e.s_sd_m, e.s_q05_m, e.s_q95_m, e.speed_mps, e.on_route_prob, lz))
        sm = jf.smoothed()
        out[precision] = (np.array(rows), np.array([(e.s_m, e.s_sd_m, e.on_route_prob) for e in sm]), jf.dtype)
    (d, ds, t64), (f, fs, t32) = out["double"], out["single"]
    assert t64 == np.float64 and t32 == np.float32
    assert d[:, 0].max() > 2000.0 and d[:, 0].min() < 100.0      # the belief went the whole way
    np.testing.assert_allclose(f[:, :5], d[:, :5], atol=1e-3)     # metres and m/s (measured: 6e-5)
    np.testing.assert_allclose(f[:, 5], d[:, 5], atol=1e-4)
    np.testing.assert_allclose(f[:, 6], d[:, 6], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(fs[:, :2], ds[:, :2], atol=1e-3)
    np.testing.assert_allclose(fs[:, 2], ds[:, 2], atol=1e-4)
    # 'auto' keeps the car route's grids in double and takes single for a grid of 10^4 cells
    from fusion.estimators.joint_config import SINGLE_ABOVE_STATES
    car = JointGrid.make(5919.0, 40, JointFilterConfig(cell_m=5.0))
    assert car.centres_m.size * car.speeds_mps.size <= SINGLE_ABOVE_STATES
    assert JointFilter(car, JointFilterConfig(cell_m=5.0, leave_prob=0.0)).dtype == np.float64
    big = JointGrid.make(100_000.0, 1250, JointFilterConfig())
    assert JointFilter(big, JointFilterConfig(leave_prob=0.0)).dtype == np.float32
    with pytest.raises(ValueError, match="precision"):
        JointFilterConfig(precision="half")


def test_setting_the_belief_keeps_it_through_a_refused_update():
    # the setters copy into the filter's own arrays: a belief set from a view of itself (or
    # from any array) is still there after an update that the evidence refuses
    cfg = JointFilterConfig(cell_m=10.0, speed_max_mps=5.0)
    grid = JointGrid.make(200.0, 2, cfg)
    jf = JointFilter(grid, cfg)
    for steps in range(2):          # (each step holds the belief in the other of its two arrays)
        jf.predict(1.0)
        jf.belief = jf.belief
        jf.off = jf.off
        before = jf.belief.copy(), jf.off.copy()
        with pytest.raises(ValueError, match="rules out every state"):
            jf.update(np.zeros(2), 3.0, 1.0)
        np.testing.assert_array_equal(jf.belief, before[0])
        np.testing.assert_array_equal(jf.off, before[1])
    mine = np.full(jf.belief.shape, 1.0 / jf.belief.size)
    jf.belief = mine
    jf.predict(1.0)
    assert np.all(mine == 1.0 / mine.size)          # the caller's array is not the filter's


def test_joint_filter_read_or_not_gives_the_same_numbers(rng):
    # the filter holds its belief unnormalised between a window's evidence and the next
    # prediction: reading it (which normalises it) after every window, or never, must give
    # the same estimates and evidence, also with two updates and no prediction between and
    # with a normaliser below 1e-308 (whose inverse is not a float)
    cfg = JointFilterConfig(cell_m=10.0, speed_max_mps=20.0, leave_prob=1e-3)
    grid = JointGrid.make(1500.0, 10, cfg)
    runs = []
    for read in (False, True):
        jf = JointFilter(grid, cfg)
        r = np.random.default_rng(3)
        out = []
        for k in range(60):
            jf.predict(2.0)
            lik = r.uniform(0.05, 1.0, 10) * (1e-310 if k == 30 else 1.0)
            lz = jf.update(lik, 8.0 + r.normal(), 1.0, window=k)
            if read:
                assert jf.belief.sum() + jf.off.sum() == pytest.approx(1.0)
            if k % 10 == 5:     # a second window's evidence, no prediction between
                lz += jf.update(lik[::-1], 8.0, 1.0, window=k)
                if read:
                    assert jf.belief.sum() + jf.off.sum() == pytest.approx(1.0)
            e = jf.estimate(lz)
            out.append((e.s_m, e.s_sd_m, e.speed_mps, e.on_route_prob, lz, jf.log_evidence))
        runs.append(np.array(out))
    assert np.all(np.isfinite(runs[0]))
    # (to 1e-7: the window of 1e-310 weighs subnormal numbers, of fewer digits)
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-7, atol=1e-9)
    # the evidence of the windows adds up: the two-update windows count both
    assert runs[0][-1, 5] == pytest.approx(runs[0][:, 4].sum(), rel=1e-12)
    # an edit in place drops the marginals the last update kept for the estimate
    jf.belief[:] = 0.0
    jf.belief[3, 8] = 1.0
    jf.off[:] = 0.0
    assert jf.estimate().s_m == pytest.approx(grid.centres_m[3])


def test_off_route_layer_follows_the_evidence():
    # the chance of being on the route falls while the position evidence says "not here"
    # everywhere (a cell ratio below 1 against off the route, a segmentor with no opinion),
    # and comes back when it says "here"; without the layer it is always 1
    cfg = JointFilterConfig(cell_m=10.0, speed_max_mps=15.0, leave_prob=1e-3, join_prob=0.05)
    grid = JointGrid.make(2000.0, 10, cfg)
    jf = JointFilter(grid, cfg)
    flat = np.ones(10)
    p = [jf.estimate().on_route_prob]
    for k in range(40):
        jf.predict(2.0)
        jf.update(flat, 10.0, 1.0, cell_likelihood=np.full(grid.centres_m.size, 0.5 if k < 20 else 2.0))
        p.append(jf.estimate().on_route_prob)
    assert p[0] == 1.0 and p[1] == pytest.approx(1.0, abs=1e-2)
    assert p[20] < 0.1 < 0.9 < p[40]
    assert np.all(np.diff(p[1:21]) < 0) and np.all(np.diff(p[22:41]) > 0)
    # the position keeps moving with the speed while off the route (the shadow): 40 windows
    # of 2 s at about 10 m/s
    assert jf.estimate().s_m == pytest.approx(800.0, abs=60.0)
    cfg0 = JointFilterConfig(cell_m=10.0, speed_max_mps=15.0, leave_prob=0.0)
    jf0 = JointFilter(grid, cfg0)
    for _ in range(5):
        jf0.predict(2.0)
        jf0.update(flat, 10.0, 1.0, cell_likelihood=np.full(grid.centres_m.size, 0.5))
    assert jf0.off is None and jf0.estimate().on_route_prob == 1.0
    with pytest.raises(ValueError, match="join_prob"):
        JointFilterConfig(join_prob=0.0)


def test_joint_estimate_reports_quantiles_and_modes():
    cfg = JointFilterConfig(cell_m=10.0)
    grid = JointGrid.make(1000.0, 10, cfg)
    jf = JointFilter(grid, cfg, start="uniform")
    m = np.zeros(grid.centres_m.size)
    m[[5, 75]] = 0.5                                       # two cells, 700 m apart
    jf.belief = np.outer(m, np.ones(grid.speeds_mps.size) / grid.speeds_mps.size)
    est = jf.estimate()
    assert est.multimodal
    assert est.s_mean_m == pytest.approx(0.5 * (55 + 755))
    assert est.s_q05_m < 100 and est.s_q95_m > 700
    # the position reported is the median: inside the heavier mode, never between the two
    # (where the mean falls, 400 m from either)
    m[[5, 75]] = 0.4, 0.6
    jf.belief = np.outer(m, np.ones(grid.speeds_mps.size) / grid.speeds_mps.size)
    est = jf.estimate()
    assert est.s_mean_m == pytest.approx(0.4 * 55 + 0.6 * 755)
    assert est.s_m == pytest.approx(750.0 + 10.0 * (0.1 / 0.6))     # linear inside its cell
    assert est.s_map_m == pytest.approx(755.0)
    m[:] = 0
    m[40:45] = 0.2
    jf.belief = np.outer(m, np.ones(grid.speeds_mps.size) / grid.speeds_mps.size)
    est = jf.estimate()
    assert not est.multimodal
    assert est.s_q05_m == pytest.approx(402.5) and est.s_q95_m == pytest.approx(447.5)
    assert est.s_m == pytest.approx(425.0) and est.s_mean_m == pytest.approx(425.0)
    assert est.s_sd_m == pytest.approx(np.sqrt(200 + 100 / 12))
