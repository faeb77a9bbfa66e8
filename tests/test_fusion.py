"""The positioner end to end on the tiny simulated campaign: fit, locate, save and load,
the online path, smoothing and recovery (the streaming front end: tests/test_frontend.py)."""
import numpy as np
import pytest
from sklearn.base import clone

from fusion import PositionerConfig, RoutePositioner
from segmentors import ForestSegmentor

# --------------------------------------------------------------------------- end to end


def test_positioner_locates_test_drives(trained):
    from fusion.evaluate import evaluate_drives, summarise

    c, pos = trained
    res = evaluate_drives(pos, [(d.drive_id, c.recording(d), c.truth(d)) for d in c.split("test")])
    s = summarise(res)
    tk = res[0].track
    assert tk.posterior.shape == (len(tk), 7)
    np.testing.assert_allclose(tk.posterior.sum(axis=1), 1.0)
    assert np.all((tk.s_m >= 0) & (tk.s_m <= c.route.length_m))
    # absolute bounds on a 700 m route of 7 segments (a uniform guess: 233 m in mean; a
    # perfect segmentor with the midpoint: 25 m)
    assert s["fused"]["mean_m"] < 60.0
    assert s["fused"]["mean_m"] < 0.5 * s["raw"]["mean_m"]
    assert s["hmm"]["mean_m"] <= s["raw"]["mean_m"]
    # the posterior's own sd covers the truth (nothing added afterwards) without being
    # uselessly wide. Untuned, on three drives: one of them (d008) dead-reckons about 30 %
    # long while the training drives agree on their scale within 5 %, and its band covers
    # the truth only half of the time (0.73 over the three; the 10-drive car benchmark: 99 %)
    assert 0.7 <= s["fused"]["within_2sd"] <= 1.0
    assert np.median(np.concatenate([r.track.s_sd_m for r in res])) < 50.0
    assert np.all(tk.s_q05_m <= tk.s_m + 1e-9) and np.all(tk.s_m <= tk.s_q95_m + 1e-9)
    # the real-time locator is the batch one replayed in 1 s chunks
    assert s["online"]["mean_m"] == pytest.approx(s["fused"]["mean_m"], rel=1e-9)
    # the front end's speed against the truth, on the moving windows only
    from fusion.evaluate import MOVING_MPS, front_end_speed_calibration

    r, truth = res[0], c.truth(c.split("test")[0])
    # (over each step, as the front end's speeds are: from the last window's centre)
    half = 0.5 * pos.config.preprocess.window_s
    starts = np.concatenate([tk.time_s[:1] - half, tk.time_s[:-1]])
    inside = [(truth.time_s >= a) & (truth.time_s < t) for a, t in zip(starts, tk.time_s)]
    v_win = np.array([truth.speed_mps[m].mean() for m in inside])
    assert r.speed_error.size == np.count_nonzero(v_win >= MOVING_MPS) > 0
    assert r.speed_error.shape == r.speed_sd.shape and np.all(r.speed_sd > 0)
    f = front_end_speed_calibration(res)
    assert f["n_windows"] == sum(x.speed_error.size for x in res)
    assert 0.0 < f["rms_error_mps"] < 3.0 and np.isfinite(f["z_rms"])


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
    # a model of format 6 (before the standstill rule) is read as it was trained and tuned: its
    # filter hears the segmentor at every speed
    import json

    mf = tmp_path / "m" / "positioner.json"
    meta = json.loads(mf.read_text())
    assert meta["format"] == 13 and meta["config"]["joint"]["still_speed_mps"] == pos.config.joint.still_speed_mps
    assert meta["config"]["axle_echo"] == pos.config.axle_echo
    # format 9 held the axle echo as a bool; a format-5 file, with no echo, has no such key
    for fmt, echo, mode in ((9, False, "off"), (9, True, "on"), (5, None, "off")):
        old = {**meta, "format": fmt, "config": {k: v for k, v in meta["config"].items() if k != "axle_echo"}}
        if echo is not None:
            old["config"]["axle_echo"] = echo
        mf.write_text(json.dumps(old))
        assert RoutePositioner.load(tmp_path / "m", route=c.route).config.axle_echo == mode, (fmt, echo)
    mf.write_text(json.dumps(meta))
    assert meta["config"]["joint"]["start_from_profile"] is True
    assert meta["train_rate_hz"] == pytest.approx(min(c.recording(d).accel_rate_hz
                                                      for d in c.split("train") + c.split("val")))
    # format 10 (before the profile's pull was weighted by the dead reckoning's trust): the
    # full pull always, and so another track
    assert meta["config"]["joint"]["profile_trust_sd_mps"] == pos.config.joint.profile_trust_sd_mps > 0
    m10 = {**meta, "format": 10, "config": {**meta["config"], "joint": {
        k: v for k, v in meta["config"]["joint"].items() if k not in ("profile_trust_sd_mps", "accel_tail_prob")}}}
    mf.write_text(json.dumps(m10))
    old10 = RoutePositioner.load(tmp_path / "m", route=c.route)
    assert old10.config.joint.profile_trust_sd_mps == 0.0 and old10.config.joint.accel_tail_prob == 0.0
    # its saved walk stays; one without the key was trained with the old default, 1 m/s²
    assert old10.config.joint.accel_sd_mps2 == pos.config.joint.accel_sd_mps2 == 0.5
    m10["config"]["joint"].pop("accel_sd_mps2")
    mf.write_text(json.dumps(m10))
    assert RoutePositioner.load(tmp_path / "m", route=c.route).config.joint.accel_sd_mps2 == 1.0
    assert pos.config.joint.accel_tail_prob > 0
    assert not np.array_equal(old10.locate(rec).s_m, a.s_m)
    # format 11 (before the dead reckoning's change of speed drove the speed): no control
    assert meta["config"]["joint"]["control_sd_mps2"] == pos.config.joint.control_sd_mps2 > 0
    m11 = {**meta, "format": 11, "config": {**meta["config"], "joint": {
        k: v for k, v in meta["config"]["joint"].items() if k != "control_sd_mps2"}}}
    mf.write_text(json.dumps(m11))
    old11 = RoutePositioner.load(tmp_path / "m", route=c.route)
    assert old11.config.joint.control_sd_mps2 == 0.0
    assert old11.config.joint.profile_trust_sd_mps == pos.config.joint.profile_trust_sd_mps
    assert not np.array_equal(old11.locate(rec).s_m, a.s_m)
    # format 12 (before the level was heard once per reading): every window's level in full
    assert meta["config"]["joint"]["level_per_reading"] is True
    m12 = {**meta, "format": 12, "config": {**meta["config"], "joint": {
        k: v for k, v in meta["config"]["joint"].items() if k != "level_per_reading"}}}
    mf.write_text(json.dumps(m12))
    old12 = RoutePositioner.load(tmp_path / "m", route=c.route)
    assert old12.config.joint.level_per_reading is False
    assert old12.config.joint.control_sd_mps2 == pos.config.joint.control_sd_mps2
    assert not np.array_equal(old12.locate(rec).s_m, a.s_m)
    mf.write_text(json.dumps(meta))
    # format 8 (before the training rate was kept): read, and its recordings not rate-checked
    meta["format"] = 8
    del meta["train_rate_hz"]
    mf.write_text(json.dumps(meta))
    old8 = RoutePositioner.load(tmp_path / "m", route=c.route)
    assert old8.train_rate_hz_ is None
    np.testing.assert_array_equal(old8.locate(rec).s_m, a.s_m)
    # format 7 (before the start's speed from the profile): its filter starts at any speed
    del meta["config"]["joint"]["start_from_profile"]
    meta["format"] = 7
    mf.write_text(json.dumps(meta))
    old = RoutePositioner.load(tmp_path / "m", route=c.route)
    assert old.config.joint.start_from_profile is False and old.config.joint.still_speed_mps == pos.config.joint.still_speed_mps
    a7 = old.locate(rec)
    assert not np.array_equal(a7.s_m, a.s_m)
    old.config = pos.config
    np.testing.assert_array_equal(old.locate(rec).s_m, a.s_m)
    meta["format"] = 6
    del meta["config"]["joint"]["still_speed_mps"], meta["config"]["min_train_speed_mps"]
    mf.write_text(json.dumps(meta))
    old = RoutePositioner.load(tmp_path / "m", route=c.route)
    assert old.config.joint.still_speed_mps == 0.0 and old.config.min_train_speed_mps == 0.0
    assert old.config.joint.start_from_profile is False
    assert RoutePositioner.load(tmp_path / "m").config.hmm == pos.config.hmm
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


def test_without_the_dead_reckoning_the_segmentor_and_the_profile_beat_constant_speed(trained):
    # the front end that knows no speed (speed 0, sd 30 m/s: its "unknown") hands the speed to
    # the route's profile (the pull's full weight, fusion.fuser): positioning from the segmentor and the
    # profile alone beats the training drives' mean speed on every test drive (measured, mean
    # error: 25.9 / 132.6 / 25.1 m against 70.7 / 168.0 / 69.4 m)
    from fusion.estimators.baselines import constant_speed_track

    c, pos = trained
    prof = pos.speed_profile_
    ours, theirs = [], []
    for d in c.split("test"):
        truth = c.truth(d)
        t, proba, v, vsd, env = pos._inputs(c.recording(d))
        s_true = np.interp(t, truth.time_s, truth.s_m)
        blind = pos._run(t, proba, np.zeros_like(v), np.full_like(vsd, 30.0), env)
        const = constant_speed_track(t, prof.mean_speed_mps, c.route.length_m)
        ours.append(np.mean(np.abs(blind.s_m - s_true)))
        theirs.append(np.mean(np.abs(const - s_true)))
        assert ours[-1] < theirs[-1], d.drive_id
    assert np.mean(ours) < 0.7 * np.mean(theirs)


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


def test_segmentor_learns_from_moving_windows_only(trained):
    # two drives' labels: the first stands 5 windows at the start and 4 at a light, the
    # second moves throughout; only the windows that move at 1 m/s or more train the
    # segmentor (the speed profile and the maps still see every window)
    _, pos = trained
    t = np.arange(30.0)
    s1 = np.concatenate([np.zeros(5), 8.0 * np.arange(1, 11), np.full(4, 80.0), 80.0 + 8.0 * np.arange(1, 12)])
    s2 = 10.0 * t
    keep = pos._moving(np.concatenate([s1, s2]), np.concatenate([t, t]), np.array([30, 30]))
    assert keep.size == 60 and keep[30:].all()
    # np.gradient's central differences: a window beside a stop's first or last one moves at 4 m/s
    np.testing.assert_array_equal(np.flatnonzero(~keep[:30]), [0, 1, 2, 3, 15, 16, 17])
    assert pos._moving(np.zeros(10), np.arange(10.0), np.array([10])).all()     # none moves: all
    # and fit hands the segmentor (and the class prior) those windows only
    c, _ = trained
    seen = {}

    class Recorder(ForestSegmentor):
        def fit(self, X, y, **kw):
            seen["y"] = np.asarray(y)
            return super().fit(X, y, **kw)

    drives = c.split("train")[:2]
    recs, truths = [c.recording(d) for d in drives], [c.truth(d) for d in drives]
    p = RoutePositioner(c.route, Recorder(n_estimators=5, n_jobs=1, random_state=0), n_segments=7)
    X, y, s, tt, n = p._dataset(recs, truths)
    mv = p._moving(s, tt, n)
    p.fit(recs, truths)
    assert 0 < mv.sum() < mv.size                 # the simulated drives start standing
    np.testing.assert_array_equal(seen["y"], y[mv])
    np.testing.assert_allclose(p.class_prior_, (np.bincount(y[mv], minlength=7) + 1.0) / (mv.sum() + 7))
    off = RoutePositioner(pos.route, ForestSegmentor(), n_segments=7, config=PositionerConfig(n_segments=7,
                                                                                        min_train_speed_mps=0.0))
    assert off._moving(s1, t, np.array([30])).all()
    with pytest.raises(ValueError, match="min_train_speed_mps"):
        PositionerConfig(min_train_speed_mps=-1.0)


def test_online_locator_equals_the_batch_one(trained):
    # locate() replays the streaming path: any chunking gives the batch numbers, for every
    # estimator (forest segmentor: its probabilities do not depend on the batch size)
    from fusion import OnlineLocator

    c, pos = trained
    rng = np.random.default_rng(5)
    for d in c.split("test")[:2]:
        rec = c.recording(d)
        tk = pos.locate(rec)
        rate = rec.accel_rate_hz
        imu = rec.aligned(rate)
        for max_chunk in (500, 37):
            loc = OnlineLocator(pos, rate, t0_s=imu.time_s[0])
            fixes, i = [], 0
            while i < imu.time_s.size:
                k = int(rng.integers(1, max_chunk))
                fixes += loc.push(imu.accel_b[i:i + k], imu.gyro_b[i:i + k])
                i += k
            fixes += loc.flush()
            assert len(fixes) == len(tk)
            np.testing.assert_allclose([f.time_s for f in fixes], tk.time_s, rtol=0, atol=1e-9)
            for field, col in (("s_m", tk.s_m), ("s_mean_m", tk.s_mean_m), ("s_sd_m", tk.s_sd_m), ("speed_mps", tk.speed_mps),
                               ("s_q05_m", tk.s_q05_m), ("s_q95_m", tk.s_q95_m)):
                np.testing.assert_allclose([getattr(f, field) for f in fixes], col, rtol=0, atol=1e-9)
            for field, col in (("segment_hmm", tk.segment_hmm), ("segment_paper", tk.segment_paper),
                               ("segment_raw", tk.segment_raw)):
                np.testing.assert_array_equal([getattr(f, field) for f in fixes], col)
            assert loc.mounting is not None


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


def test_fixed_lag_and_smoothing_on_drives(trained):
    # the fixed lag of K windows sits between the filter (K = 0) and the full smoother, and
    # with a lag as long as the drive it is the smoother
    from fusion import OnlineLocator
    from fusion.metrics import distance_errors

    c, pos = trained
    d = c.split("test")[0]
    rec, truth = c.recording(d), c.truth(d)
    tk = pos.locate(rec, smooth=True)
    rate = rec.accel_rate_hz
    imu = rec.aligned(rate)

    def online(lag):
        loc = OnlineLocator(pos, rate, t0_s=imu.time_s[0], lag_windows=lag)
        fixes = []
        for i in range(0, imu.time_s.size, int(rate)):
            fixes += loc.push(imu.accel_b[i:i + int(rate)], imu.gyro_b[i:i + int(rate)])
        return fixes + loc.flush()

    f0, f5, fall = online(0), online(5), online(10_000)
    assert len(f0) == len(f5) == len(fall) == len(tk)
    np.testing.assert_allclose([f.s_m for f in f0], tk.s_m, atol=1e-9)
    np.testing.assert_allclose([f.s_m for f in fall], tk.s_smooth_m, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose([f.time_s for f in f5], tk.time_s, atol=1e-9)
    s_true = np.interp(tk.time_s, truth.time_s, truth.s_m)
    err = {k: np.mean(distance_errors(c.route, np.array([f.s_m for f in v]), s_true))
           for k, v in (("0", f0), ("5", f5), ("all", fall))}
    assert err["5"] <= err["0"] + 5.0
    # smoothing need not win on every drive (on this one, SIM_VERSION 7: 9.5 m against the
    # filter's 7.9 m), nor over three drives of a tiny campaign: it did (9.3 m against 9.7 m)
    # until P took its gravity norm from the quietest blocks (session 17); since, 8.8 against
    # 8.3 m. On two drives the dead reckoning reads the first set-off 15 % slow, and the
    # smoother, anchored by the segmentor's later windows, carries that back: their first 8
    # windows lie 10 m further ahead than the filter's. The campaigns of the benchmark show
    # what smoothing is worth (car 6.25 -> 5.14 m, car-quick 12.7 -> 7.8 m); here it must not
    # lose more than a metre
    ferr = {"0": [], "all": []}
    for dd in c.split("test"):
        r_, tr_ = c.recording(dd), c.truth(dd)
        tk_ = pos.locate(r_, smooth=True)
        st = np.interp(tk_.time_s, tr_.time_s, tr_.s_m)
        ferr["0"].append(np.mean(distance_errors(c.route, tk_.s_m, st)))
        ferr["all"].append(np.mean(distance_errors(c.route, tk_.s_smooth_m, st)))
    assert np.mean(ferr["all"]) <= np.mean(ferr["0"]) + 1.0
    # the lag-5 fix of window k is the batch smoother run on windows 0..k+5 only
    t, proba, v, vsd, env = pos._inputs(rec)
    k = len(tk) // 2
    part = pos._run(t[:k + 6], proba[:k + 6], v[:k + 6], vsd[:k + 6], env[:k + 6], smooth=True)
    assert f5[k].s_m == pytest.approx(part.s_smooth_m[k], rel=1e-5, abs=1e-3)
    with pytest.raises(ValueError, match="lag_windows must be an integer >= 0"):
        OnlineLocator(pos, rate, lag_windows=-1)


def test_joint_filter_recovers_from_wrong_windows_and_a_gap(trained):
    # 20 confidently wrong windows in a row (the segmentor sure of the segment farthest away),
    # and a 30 s hole in the evidence: the error returns to its usual level within a stated
    # number of windows (the tiny campaign's drives: 60 windows of 2 s)
    from fusion.metrics import distance_errors

    c, pos = trained
    d = c.split("test")[1]
    rec, truth = c.recording(d), c.truth(d)
    t, proba, v, vsd, env = pos._inputs(rec)
    s_true = np.interp(t, truth.time_s, truth.s_m)
    base = distance_errors(c.route, pos._run(t, proba, v, vsd, env).s_m, s_true)
    assert t.size >= 55
    k0 = 5
    bad = proba.copy()
    n_bad = 20
    far = np.where(np.arange(7)[None, :] == (6 - np.argmax(proba[k0:k0 + n_bad], axis=1))[:, None], 0.97, 0.005)
    bad[k0:k0 + n_bad] = far / far.sum(axis=1, keepdims=True)
    # with the default tempering (HMMConfig.emission_power 0.5) they barely move it (measured:
    # 14.8 m at most); trusted in full (power 1), they pull it away, and it comes back
    tempered = distance_errors(c.route, pos._run(t, bad, v, vsd, env).s_m, s_true)
    assert pos.config.hmm.emission_power == 0.5 and np.max(tempered[k0:k0 + n_bad]) < 40.0
    from dataclasses import replace

    config = pos.config
    pos.config = replace(config, hmm=replace(config.hmm, emission_power=1.0))
    try:
        tk_bad = pos._run(t, bad, v, vsd, env)
        err, err_mean = (distance_errors(c.route, s, s_true) for s in (tk_bad.s_m, tk_bad.s_mean_m))
        base1 = distance_errors(c.route, pos._run(t, proba, v, vsd, env).s_m, s_true)
    finally:
        pos.config = config
    # back within 50 m of the undisturbed run from the window after the last wrong one, and
    # within 10 m from the seventh (at relocate_prob 1e-5, ten wrong windows pulled it 200 m and
    # more away and it came back within 20 windows of the last: 8 on SIM_VERSION 7 and 8, 18
    # on SIM_VERSION 9; at 1e-6 the pull peaks at 159 m five windows in, and from the tenth
    # wrong window on it is within 6 m of the undisturbed run while the wrong windows go on;
    # with the profile's pull weighted by the dead reckoning's trust, profile_trust_sd_mps = 8,
    # the wrong windows pull it 129 m away instead of 220 m, and from the window after the
    # last it is 26 m at most from the undisturbed run, 12 m from the sixth; at the full pull,
    # 6.5 m from the first. Session 23's stiffer speed (a walk of 0.5 m/s² with 3 % of 3 m/s²,
    # for 1 m/s²) keeps this drive's speed behind its starts after the stops: undisturbed,
    # 36 m at most over those windows, 20 m before (24 m and less with 1 m/s²); 43 m from the
    # undisturbed run at the window after the last wrong one, 5 m and less from the seventh.
    # Session 24's control input (the dead reckoning's change of speed) and the step speeds:
    # the wrong windows pull it 85 m away, and it is 11.2 m at most from the undisturbed run
    # from the window after the last, 4.9 m from the seventh)
    after = k0 + n_bad
    # Session 28: the position reported is the posterior median. The wrong windows pull a part
    # of the belief away (its mean goes 64 m off), but the median stays in the heavier mode
    # (11.9 m off at most; the mean as the point estimate went 85 m off); afterwards the
    # reported position is 7.8 m at most from the undisturbed run, 4.8 m from the seventh
    assert np.max(err_mean[k0:k0 + n_bad]) > 50.0  # the wrong windows did pull the belief away
    assert np.max(err[k0:k0 + n_bad]) < 30.0       # but not the median
    assert np.max(base1[k0:k0 + n_bad]) < 40.0 and np.max(base[k0:k0 + n_bad]) < 40.0
    assert np.max(np.abs(err[after:] - base1[after:])) <= 50.0
    assert np.max(np.abs(err[after + 7:] - base1[after + 7:])) <= 10.0
    # a 30 s gap: the windows of half a minute are missing; time jumps
    keep = np.ones(t.size, bool)
    k1 = 10
    keep[k1:k1 + 15] = False
    err_gap = distance_errors(c.route, pos._run(t[keep], proba[keep], v[keep], vsd[keep], env[keep]).s_m, s_true[keep])
    # after the gap, within 28 windows (56 s) back to within 15 m of what the full evidence
    # gives (measured, SIM_VERSION 7: 28 m after 10 windows, at most 10 m from 18 on; drives
    # of one road now differ at metre scales, and the road profile re-anchors more slowly;
    # since the turn-speed gate and the yaw refinement of commits 24c8c14 and 4790331: 29 m
    # after 10 windows, 8-23 m from 11 to 22, 9.8 m at 23, under 2 m from 24 on; since P's
    # gravity norm is that of its quietest blocks, session 17: 15.6 m at 23, under 1 m from
    # 24 on; since the emission floor of 0.2, which lets each window weigh a segment less,
    # commit d153842: 18.4 m at 24, 9.9 m at 25, under 3 m from 27 on; since the default
    # emission power of 0.5, which weighs each window less again: 29.3 m at 25, 14.1 m at 27,
    # 6.1 m at 28, under 2 m from 29 on)
    assert np.max(np.abs(err_gap[k1 + 28:] - base[k1 + 15 + 28:])) <= 15.0

