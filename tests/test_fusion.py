import itertools

import numpy as np
import pytest
from sklearn.base import clone

from fusion import PositionerConfig, RoutePositioner
from fusion.estimators import (AlongRouteKFConfig, HMMConfig, forward_filter, kf_predict, kf_segment_update,
                               kf_speed_update, move_probabilities, paper_logic, transition_matrix)
from segmentors import ForestSegmentor
from strapdown.kalman import correct, predict


def test_paper_logic_cases():
    np.testing.assert_array_equal(paper_logic([0, 1, 5, 1, 2, 2, 0, 3]), [0, 1, 1, 1, 2, 2, 2, 3])
    np.testing.assert_array_equal(paper_logic([3, 0, 1], start=0), [0, 0, 1])


def test_hmm_in_its_limit_is_the_paper_logic():
    rng = np.random.default_rng(0)
    n = 12
    cfg = HMMConfig(back_prob=0.0, relocate_prob=0.0, emission_floor=1e-12, max_move=1, hard=True)
    moves = np.array([0.6, 0.4])   # stay more likely than advance
    for _ in range(20):
        raw = np.clip(np.cumsum(rng.integers(0, 2, 60)) + rng.integers(-3, 4, 60) * (rng.random(60) < 0.3), 0, n - 1)
        onehot = np.eye(n)[raw]
        post = forward_filter(onehot, np.tile(moves, (raw.size, 1)), cfg)
        np.testing.assert_array_equal(post.argmax(axis=1), paper_logic(raw))


def test_forward_filter_matches_brute_force():
    rng = np.random.default_rng(1)
    n, T = 4, 5
    cfg = HMMConfig(back_prob=0.05, relocate_prob=0.01, emission_floor=0.0, max_move=2)
    moves = np.array([0.5, 0.3, 0.2])
    L = rng.random((T, n))
    post = forward_filter(L, np.tile(moves, (T, 1)), cfg)
    Tm = transition_matrix(n, moves, cfg)
    init = np.zeros(n); init[0] = 1.0
    for t in range(T):
        marg = np.zeros(n)
        for path in itertools.product(range(n), repeat=t + 1):
            p, prev = 1.0, None
            for k, s in enumerate(path):
                p *= (init @ Tm)[s] if k == 0 else Tm[prev, s]
                p *= L[k, s]
                prev = s
            marg[path[-1]] += p
        np.testing.assert_allclose(post[t], marg / marg.sum(), rtol=1e-10)


def test_move_probabilities():
    p = move_probabilities(0.0, 0.01, 100.0)
    assert p[0] == pytest.approx(1.0, abs=1e-6)
    p = move_probabilities(50.0, 1.0, 100.0)   # half a segment: half the time into the next
    assert p.sum() == pytest.approx(1.0)
    assert p[0] == pytest.approx(0.5, abs=0.05) and p[1] == pytest.approx(0.5, abs=0.05)
    p = move_probabilities(250.0, 1.0, 100.0)
    assert p[2] + p[3] == pytest.approx(1.0, abs=1e-6)


def test_kalman_equals_batch_least_squares():
    """Speed-only updates of the along-route KF against the batch solution of the same
    linear-Gaussian problem (Rauch's equivalence: the last filtered state is the batch one)."""
    rng = np.random.default_rng(2)
    cfg = AlongRouteKFConfig(accel_sd=0.5, speed_sd_floor=0.0)
    dt, K = 2.0, 15
    x0, P0 = np.array([0.0, 5.0]), np.diag([4.0, 1.0])
    z = 5.0 + rng.normal(0, 0.8, K)
    x, P = x0.copy(), P0.copy()
    for k in range(K):
        x, P = kf_predict(x, P, dt, cfg)
        x, P = kf_speed_update(x, P, z[k], 0.8, cfg)
    # batch: unknowns u = (x_0, w_0..w_K-1) with x_k+1 = F x_k + G w_k (white acceleration)
    F = np.array([[1.0, dt], [0.0, 1.0]])
    G = np.array([dt ** 2 / 2, dt])
    n = 2 + K

    def state_map(k):   # x_k = M_k u
        M = np.zeros((2, n))
        M[:, :2] = np.linalg.matrix_power(F, k)
        for j in range(k):
            M[:, 2 + j] = np.linalg.matrix_power(F, k - 1 - j) @ G
        return M

    H = np.vstack([np.eye(n)[:2], np.eye(n)[2:]] + [state_map(k + 1)[1:2] for k in range(K)])
    b = np.concatenate([x0, np.zeros(K), z])
    w = np.concatenate([1 / np.diag(P0), np.full(K, 1 / cfg.accel_sd ** 2), np.full(K, 1 / 0.8 ** 2)])
    info = H.T @ (w[:, None] * H)
    sol = np.linalg.solve(info, H.T @ (w * b))
    cov = np.linalg.inv(info)
    MK = state_map(K)
    np.testing.assert_allclose(x, MK @ sol, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(P, MK @ cov @ MK.T, rtol=1e-6, atol=1e-8)


def test_kalman_is_statistically_consistent():
    """Over seeded Monte Carlo runs the normalised errors have RMS near 1."""
    cfg = AlongRouteKFConfig(accel_sd=0.5, speed_sd_floor=0.0)
    dt = 2.0
    F = np.array([[1.0, dt], [0.0, 1.0]])
    G = np.array([dt ** 2 / 2, dt])   # white acceleration over the step
    nees = []
    for seed in range(200):
        rng = np.random.default_rng(seed)
        truth = np.array([0.0, 10.0])
        x, P = truth + rng.normal(0, [3.0, 1.0]), np.diag([9.0, 1.0])
        for _ in range(20):
            truth = F @ truth + G * cfg.accel_sd * rng.normal()
            x, P = kf_predict(x, P, dt, cfg)
            x, P = kf_speed_update(x, P, truth[1] + rng.normal(0, 0.7), 0.7, cfg)
        e = x - truth
        nees.append(e @ np.linalg.solve(P, e) / 2.0)
    assert np.mean(nees) == pytest.approx(1.0, abs=0.2)


def test_segment_update_pulls_into_the_segment_and_resets():
    cfg = AlongRouteKFConfig()
    edges = np.linspace(0, 1000, 11)
    post = np.full(10, 1e-6); post[4] = 1.0; post /= post.sum()
    x, P, reset = kf_segment_update(np.array([430.0, 10.0]), np.diag([80.0 ** 2, 1.0]), post, edges, cfg)
    assert not reset and 400 <= x[0] <= 500 and P[0, 0] < 80.0 ** 2
    x, P, reset = kf_segment_update(np.array([900.0, 10.0]), np.diag([10.0 ** 2, 1.0]), post, edges, cfg)
    assert reset and 400 <= x[0] <= 500


# --------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def trained(tiny_campaign):
    c = tiny_campaign
    tr = c.split("train") + c.split("val")
    pos = RoutePositioner(c.route, ForestSegmentor(n_estimators=50, n_jobs=2, random_state=0), n_segments=7)
    pos.fit([c.recording(d) for d in tr], [c.truth(d) for d in tr])
    return c, pos


def test_positioner_locates_test_drives(trained):
    from fusion.evaluate import evaluate_drives, summarise

    c, pos = trained
    res = evaluate_drives(pos, [(d.drive_id, c.recording(d), c.truth(d)) for d in c.split("test")])
    s = summarise(res)
    tk = res[0].track
    assert tk.posterior.shape == (len(tk), 7)
    np.testing.assert_allclose(tk.posterior.sum(axis=1), 1.0)
    assert np.all((tk.s_m >= 0) & (tk.s_m <= c.route.length_m))
    # learned position beats both inertial baselines and the segmentor alone
    assert s["fused"]["mean_m"] < s["free_ins"]["mean_m"]
    assert s["fused"]["mean_m"] < s["level_dr"]["mean_m"]
    assert s["fused"]["mean_m"] < s["raw"]["mean_m"]
    assert s["hmm"]["mean_m"] <= s["raw"]["mean_m"]
    # the reported uncertainty covers the truth (statistical consistency of the filter, the
    # HMM's doubt included) without being uselessly wide: segments here are 100 m long
    assert s["fused"]["within_2sd"] >= 0.85
    assert np.median(np.concatenate([r.track.s_sd_m for r in res])) < 75.0
    # the real-time locator stays close to the batch one
    assert s["online"]["mean_m"] < 1.3 * s["fused"]["mean_m"] + 5.0


def test_positioner_save_load_and_wrong_route(trained, tmp_path):
    from fusion import Route

    c, pos = trained
    d = c.split("test")[0]
    rec = c.recording(d)
    pos.save(tmp_path / "m")
    back = RoutePositioner.load(tmp_path / "m", route=c.route)
    a, b = pos.locate(rec), back.locate(rec)
    np.testing.assert_array_equal(a.s_m, b.s_m)
    other = Route.from_latlon([10.0, 10.01], [20.0, 20.0], name="elsewhere")
    with pytest.raises(ValueError, match=r"trained on route .* not on 'elsewhere'"):
        RoutePositioner.load(tmp_path / "m", route=other)
    with pytest.raises(ValueError, match="trained on another route"):
        # a clone: refitting the fixture's own segmentor would spoil the tests after this one
        RoutePositioner(other, clone(pos.segmentor), n_segments=7).fit_windows(
            np.zeros((4, 40, 6)) + np.arange(4)[:, None, None], np.array([0, 1, 2, 3])).locate(rec)


def test_untrained_positioner_refuses(tiny_campaign):
    c = tiny_campaign
    with pytest.raises(RuntimeError, match="not trained"):
        RoutePositioner(c.route, ForestSegmentor(), n_segments=5).locate(c.recording(c.drives[0]))
    with pytest.raises(ValueError, match="n_segments must be an integer >= 2"):
        PositionerConfig(n_segments=1)


def test_positioner_drive_started_mid_route(trained):
    # a recording that begins part-way along the route: with start='uniform' the filter
    # finds its place; assuming the route's start keeps it behind for long
    from dataclasses import replace

    from fusion.metrics import distance_errors

    c, pos = trained
    errs = {}
    for start in ("uniform", "start"):
        p = RoutePositioner(c.route, pos.segmentor, config=replace(pos.config, start=start))
        p.class_prior_ = pos.class_prior_
        e = []
        for d in c.split("test"):
            rec, truth = c.recording(d), c.truth(d)
            t_mid = truth.time_s[np.searchsorted(truth.s_m, 0.4 * c.route.length_m)]
            tk = p.locate(rec.slice(t_mid, rec.imu_span_s[1]))
            s_true = np.interp(tk.time_s, truth.time_s, truth.s_m)
            e.append(distance_errors(c.route, tk.s_m, s_true))
        errs[start] = np.mean(np.concatenate(e))
    assert errs["uniform"] < 120.0
    assert errs["uniform"] < errs["start"]


def test_tune_emission_power_on_held_out_drives(trained, tmp_path):
    from dataclasses import replace

    from fusion.metrics import distance_errors

    c, pos = trained
    p = RoutePositioner(c.route, pos.segmentor, config=pos.config)
    p.class_prior_ = pos.class_prior_
    held = c.split("test")
    table = p.tune([c.recording(d) for d in held], [c.truth(d) for d in held], powers=(0.3, 1.0),
                   speed_floors=(1.0, 10.0))
    assert set(table) == {(0.3, 1.0), (0.3, 10.0), (1.0, 1.0), (1.0, 10.0)}
    best = (p.config.hmm.emission_power, p.config.kf.speed_sd_floor)
    assert table[best] <= 1.03 * min(table.values()) and p.tuning_["emission_power"] == best[0]
    better_tied = [k for k, v in table.items() if v <= 1.03 * min(table.values()) and (k[0], -k[1]) > (best[0], -best[1])]
    assert not better_tied
    assert p.tuning_["speed_sd_floor"] == best[1]
    # the table is the mean error locate() gives with that power
    errs = []
    for d in held:
        tk = p.locate(c.recording(d))
        errs.append(distance_errors(c.route, tk.s_m, np.interp(tk.time_s, c.truth(d).time_s, c.truth(d).s_m)))
    assert np.mean(np.concatenate(errs)) == pytest.approx(table[best], rel=1e-9)
    p.save(tmp_path / "m")
    back = RoutePositioner.load(tmp_path / "m")
    assert back.config.hmm.emission_power == best[0] and back.tuning_["emission_power"] == best[0]
    assert back.config.kf.speed_sd_floor == best[1]
    with pytest.raises(RuntimeError, match="needs a trained"):
        RoutePositioner(c.route, pos.segmentor, config=replace(pos.config)).tune([c.recording(held[0])])
    with pytest.raises(ValueError, match="held-out recordings"):
        p.tune([])


def test_gnss_labels_drop_windows_off_the_route(rng):
    # a drive recorded from a car park 150 m beside the route start, then along the route and
    # on past its end: only the windows on the route are labelled
    import pymap3d

    from fusion import GnssTrack, Recording, Route

    from .conftest import make_recording

    lat0, lon0 = 47.68, 17.65
    route = Route.from_latlon(*pymap3d.enu2geodetic(np.zeros(2), np.array([0.0, 600.0]), 0.0, lat0, lon0, 0.0)[:2],
                              name="straight")
    base = make_recording(rng, duration_s=120.0, gnss=False)
    tf = np.arange(0.0, 120.0, 1.0)
    # 0-20 s: from (150, -50) to (0, 0); 20-90 s: north along the route at 8 m/s; then past its end
    east = np.where(tf < 20, 150.0 * (1 - tf / 20), 0.0)
    north = np.where(tf < 20, -50.0 * (1 - tf / 20), 8.0 * (tf - 20))
    la, lo, _ = pymap3d.enu2geodetic(east, north, 0.0, lat0, lon0, 0.0)
    k = tf.size
    gnss = GnssTrack(tf, la, lo, np.zeros(k), np.full(k, 8.0), np.zeros(k), np.full(k, 4.0), np.full(k, 4.0))
    rec = Recording(base.accel_time_s, base.accel_b, base.gyro_time_s, base.gyro_b, gnss, source="garage.zip")
    pos = RoutePositioner(route, ForestSegmentor(n_estimators=5), n_segments=6)
    pre = pos.windows(rec)
    s, y = pos.labels(rec, pre)
    t = pos.window_times(pre)
    on = (t > 20 + 6) & (t < 20 + 600 / 8 - 6)     # clearly on the route
    off = (t < 20 - 6) | (t > 20 + 600 / 8 + 6)    # clearly in the car park or past the end
    assert np.all(y[on] >= 0) and np.all(y[off] == -1)
    X, yy, ss, n = pos.dataset([rec])
    assert X.shape[0] == yy.size == int(np.sum(y >= 0)) == n[0] and np.all(yy >= 0)
    far = Route.from_latlon([lat0 + 0.1, lat0 + 0.105], [lon0, lon0], name="far")
    with pytest.raises(ValueError, match=r"garage.zip: none of its \d+ windows lies on the route 'far'"):
        RoutePositioner(far, ForestSegmentor(), n_segments=4).dataset([rec])


def test_online_locator_follows_the_batch_one(trained):
    from fusion import OnlineLocator
    from fusion.metrics import distance_errors

    c, pos = trained
    rng = np.random.default_rng(5)
    e_on, e_batch = [], []
    for d in c.split("test"):
        rec, truth = c.recording(d), c.truth(d)
        tk = pos.locate(rec)
        imu = rec.aligned(100.0)

        def run(max_chunk):
            loc = OnlineLocator(pos, 100.0, t0_s=imu.time_s[0], warmup_s=40.0)
            fixes, i = [], 0
            while i < imu.time_s.size:
                k = int(rng.integers(1, max_chunk))
                fixes += loc.push(imu.accel_b[i:i + k], imu.gyro_b[i:i + k])
                i += k
            return fixes + loc.flush(), loc

        fixes, loc = run(500)
        again, _ = run(37)
        assert len(fixes) == len(again) == len(tk)              # one fix per window, any chunking
        np.testing.assert_allclose([f.s_m for f in fixes], [f.s_m for f in again], atol=1e-6)
        t_on = np.array([f.time_s for f in fixes])
        np.testing.assert_allclose(t_on, tk.time_s, atol=0.02)  # the batch's windows
        assert loc.mounting is not None
        assert all(0 <= f.s_m <= c.route.length_m and f.s_sd_m > 0 for f in fixes)
        e_on.append(distance_errors(c.route, np.array([f.s_m for f in fixes]), np.interp(t_on, truth.time_s, truth.s_m)))
        e_batch.append(distance_errors(c.route, tk.s_m, np.interp(tk.time_s, truth.time_s, truth.s_m)))
    assert np.mean(np.concatenate(e_on)) < 1.3 * np.mean(np.concatenate(e_batch)) + 5.0


def test_online_locator_refuses_bad_input(trained, tiny_campaign):
    from fusion import OnlineLocator

    c, pos = trained
    with pytest.raises(RuntimeError, match="not trained"):
        OnlineLocator(RoutePositioner(c.route, ForestSegmentor(), n_segments=7), 100.0)
    loc = OnlineLocator(pos, 100.0)
    with pytest.raises(ValueError, match="NaN"):
        loc.push(np.full((5, 3), np.nan), np.zeros((5, 3)))
    with pytest.raises(ValueError, match=r"must both have shape \(n, 3\) \(got \(5, 3\) and \(4, 3\)\)"):
        loc.push(np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="too low"):
        OnlineLocator(pos, 5.0)
