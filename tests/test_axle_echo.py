"""The axle echo: speed from the delay between the front and the rear wheels' bumps."""
import json
import numpy as np
import pytest

import strapdown as sd
from strapdown.axle_echo import AxleEcho, wheelbase_from_reference

from .conftest import require_gyor, tiny_scenario


def _vertical(rec):
    imu = rec.aligned(rec.accel_rate_hz)
    g = sd.estimate_gravity(imu.accel_b, imu.gyro_b, rate_hz=rec.accel_rate_hz)
    return imu, imu.accel_b @ (g / np.linalg.norm(g))


def _synthetic(rng, L=2.6, rate=100.0, T=120.0):
    """Vertical force from a random road met by two axles L apart, at a varying speed."""
    t = np.arange(0.0, T, 1.0 / rate)
    v = 10.0 + 3.0 * np.sin(2 * np.pi * t / 40.0)
    s = np.cumsum(v) / rate
    grid = np.arange(-10.0, s[-1] + 10.0, 0.02)
    road = np.convolve(rng.normal(size=grid.size), np.ones(5) / 5, mode="same")
    z = np.interp(s, grid, road) + np.interp(s - L, grid, road) + 0.3 * rng.normal(size=t.size)
    return t, z, v


def test_wheelbase_from_a_reference_speed(rng):
    t, z, v = _synthetic(rng, L=2.6)
    L, L_sd, n = wheelbase_from_reference(t, z, v)
    assert L == pytest.approx(2.6, rel=0.01) and 0 < L_sd < 0.1 and n > 50
    # a rate too low for the lag: nothing read, and no answer
    assert not AxleEcho(25.0, 1).enabled and AxleEcho(25.0, 1).push(z[::4]) == []
    assert wheelbase_from_reference(t[::4], z[::4], v[::4]) is None


def test_chunks_give_the_readings_of_one_push(rng):
    t, z, _ = _synthetic(rng, T=30.0)
    one = AxleEcho(100.0, 5).push(z)
    e = AxleEcho(100.0, 5)
    parts = []
    for a, b in ((0, 7), (7, 1000), (1000, 1001), (1001, z.size)):
        parts += e.push(z[a:b])
    assert [k for k, _ in parts] == [k for k, _ in one] and len(one) == 26   # every 1 s from the end of the first 4 s
    for (_, x), (_, y) in zip(parts, one):
        np.testing.assert_allclose(x, y, atol=1e-9)


def test_simulated_car_shows_its_own_wheelbase(tiny_campaign):
    from fusion.sim.campaign import campaign_world

    world = campaign_world(tiny_scenario(), seed=3)
    for d in tiny_campaign.drives[::3]:
        rec, tr = tiny_campaign.recording(d), tiny_campaign.truth(d)
        imu, z = _vertical(rec)
        est = wheelbase_from_reference(imu.time_s, z, np.interp(imu.time_s, tr.time_s, tr.speed_mps))
        true = world.vehicles[int(d.vehicle[-1])].wheelbase
        assert est is not None and est[0] == pytest.approx(true, rel=0.02), (d.drive_id, est, true)


def test_echo_in_the_speed_filter_streams_in_any_chunks(tiny_campaign):
    d = tiny_campaign.drives[0]
    rec = tiny_campaign.recording(d)
    imu = rec.aligned(rec.accel_rate_hz)
    fs = rec.accel_rate_hz
    prior = (2.6, 0.1)
    batch = sd.along_route_dead_reckoning(imu.time_s, imu.accel_b, imu.gyro_b, wheelbase_prior=prior)
    plain = sd.along_route_dead_reckoning(imu.time_s, imu.accel_b, imu.gyro_b)
    assert batch.n_echo > 20 and plain.n_echo == 0 and plain.wheelbase is None
    # the echo is a measurement: the speed is surer with it
    assert np.median(batch.speed_sd_mps) < np.median(plain.speed_sd_mps)
    s = sd.StreamingAlongRouteDR(fs, batch.mounting, t0_s=imu.time_s[0], wheelbase_prior=prior,
                                 initial_speed_sd=0.1)
    out, i = [], 0
    for n in (3, 250, 1, 999) * 200:
        if i >= imu.time_s.size:
            break
        out.append(s.push(imu.accel_b[i:i + n], imu.gyro_b[i:i + n]))
        i += n
    out.append(s.flush())
    s2 = sd.StreamingAlongRouteDR(fs, batch.mounting, t0_s=imu.time_s[0], wheelbase_prior=prior,
                                  initial_speed_sd=0.1)
    whole = [s2.push(imu.accel_b, imu.gyro_b), s2.flush()]
    va = np.concatenate([o.speed_mps for o in out])
    vb = np.concatenate([o.speed_mps for o in whole])
    np.testing.assert_allclose(va, vb, rtol=1e-9, atol=1e-9)
    assert s.wheelbase == pytest.approx(s2.wheelbase, abs=1e-9)


def test_real_exports_agree_on_their_car_and_the_echo_holds_the_distance():
    """The five Győr exports (one car): the echo's wheelbase agrees between them, and with
    the wheelbase learned from the other four, the dead-reckoned distance stays within 7 % of
    GNSS on the two exports whose plain dead reckoning is furthest off (9.5 % and 5.7 %)."""
    root = require_gyor()
    from fusion import Route, read_phyphox

    names = ["rsq_q1-00", "rsq_q2-00", "rsq_q2-01", "rsq_q3-01", "test-00"]
    recs = {n: read_phyphox(root / n) for n in names}
    est = {}
    for n, rec in recs.items():
        imu, z = _vertical(rec)
        g = rec.gnss
        fin = np.isfinite(g.speed_mps)
        est[n] = wheelbase_from_reference(imu.time_s, z, np.interp(imu.time_s, g.time_s[fin], g.speed_mps[fin]))
    values = np.array([e[0] for e in est.values()])
    assert np.all(np.abs(values / np.median(values) - 1) < 0.04), est   # measured: within 3.1 %
    assert 2.0 < np.median(values) < 3.2                 # a car's wheelbase
    for n in ("rsq_q2-01", "rsq_q3-01"):
        others = np.array([est[m][0] for m in names if m != n])
        prior = (float(others.mean()), max(float(others.std()), 0.03))
        rec = recs[n]
        route = Route.from_gnss(rec)
        g = rec.gnss
        ok = g.valid()
        t0, t1 = max(rec.imu_span_s[0], g.time_s[ok][0]), min(rec.imu_span_s[1], g.time_s[ok][-1])
        s_ref = route.distance_along(rec, np.array([t0, t1]))
        part = rec.slice(t0, t1)
        imu = part.aligned(part.accel_rate_hz)
        ratio = {}
        for key, wb in (("echo", prior), ("plain", None)):
            dr = sd.along_route_dead_reckoning(imu.time_s, imu.accel_b, imu.gyro_b, wheelbase_prior=wb)
            ratio[key] = dr.distance_m[-1] / (s_ref[1] - s_ref[0])
        assert abs(ratio["echo"] - 1) < 0.07, (n, ratio)
        assert abs(ratio["echo"] - 1) < abs(ratio["plain"] - 1), (n, ratio)


def test_positioner_learns_the_wheelbase_keeps_it_and_one_path_holds(tiny_campaign, tmp_path):
    """``axle_echo`` on: fit learns one car's wheelbase, the model file keeps it, and the batch
    locate replays the streaming path with the echo read (equal to 1e-9 in chunks)."""
    from fusion import OnlineLocator, PositionerConfig, RoutePositioner
    from fusion.sim.campaign import campaign_world
    from fusion.speed_scale import ONE_VEHICLE_SD_M
    from segmentors import ForestSegmentor

    c = tiny_campaign
    car0 = [d for d in c.drives if d.vehicle == "car0"]
    pos = RoutePositioner(c.route, ForestSegmentor(n_estimators=20, random_state=0), n_segments=7,
                          config=PositionerConfig(axle_echo=True))
    pos.fit([c.recording(d) for d in car0[:2]])
    true = campaign_world(tiny_scenario(), seed=3).vehicles[0].wheelbase
    assert pos.wheelbase_prior()[0] == pytest.approx(true, rel=0.03)
    back = RoutePositioner.load(pos.save(tmp_path / "m"))
    assert back.wheelbase_prior() == pytest.approx(pos.wheelbase_prior()) and back.config.axle_echo == "on"
    # a model saved before 'auto' holds a bool: true is 'on', false 'off'; anything else is named
    cfg = json.loads((tmp_path / "m" / "positioner.json").read_text())["config"]
    for old, mode in ((True, "on"), (False, "off")):
        assert RoutePositioner.load(json_with(tmp_path / "m", config={**cfg, "axle_echo": old})).config.axle_echo == mode
    with pytest.raises(ValueError, match=r"positioner\.json.*axle_echo"):
        RoutePositioner.load(json_with(tmp_path / "m", config={**cfg, "axle_echo": "sometimes"}))
    off = RoutePositioner(c.route, ForestSegmentor(n_estimators=20, random_state=0), n_segments=7,
                          config=PositionerConfig(axle_echo="off"))
    off.fit([c.recording(d) for d in car0[:2]])
    assert off.wheelbase_prior() is None
    # the default, 'auto': one car's drives agree on its wheelbase, so it is read; the drives
    # of the campaign's three cars do not, so none is
    auto = RoutePositioner(c.route, ForestSegmentor(n_estimators=20, random_state=0), n_segments=7)
    assert auto.config.axle_echo == "auto"
    auto.fit([c.recording(d) for d in car0[:2]])
    assert auto.wheelbase_prior() == pytest.approx(pos.wheelbase_prior())
    cars = campaign_world(tiny_scenario(), seed=3).vehicles
    mixed = [next(d for d in c.drives if d.vehicle == v.name) for v in cars]
    auto.fit([c.recording(d) for d in mixed])
    assert np.std([v.wheelbase for v in cars]) > ONE_VEHICLE_SD_M and auto.wheelbase_prior() is None
    assert auto.wheelbase_drives_m_.size == len(mixed)
    assert np.std(auto.wheelbase_drives_m_) > ONE_VEHICLE_SD_M
    rec = c.recording(car0[2])
    tk = back.locate(rec)
    imu = rec.aligned(rec.accel_rate_hz)
    loc = OnlineLocator(back, rec.accel_rate_hz, t0_s=imu.time_s[0])
    fixes, i, rng = [], 0, np.random.default_rng(2)
    while i < imu.time_s.size:
        k = int(rng.integers(1, 400))
        fixes += loc.push(imu.accel_b[i:i + k], imu.gyro_b[i:i + k])
        i += k
    fixes += loc.flush()
    np.testing.assert_allclose([f.s_m for f in fixes], tk.s_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose([f.speed_mps for f in fixes], tk.speed_mps, rtol=0, atol=1e-9)
    # and the echo changed the speed the filter saw: the same model without its wheelbase
    plain = RoutePositioner.load(tmp_path / "m")
    plain.wheelbase_ = None
    assert plain.wheelbase_prior() is None and not np.allclose(tk.speed_mps, plain.locate(rec).speed_mps)
    for bad in ([-1.0, 0.1], [2.6, 0.0], [10 ** 400, 0.1], "2.6", [2.6]):
        with pytest.raises(ValueError, match=r"positioner\.json.*wheelbase"):
            RoutePositioner.load(json_with(tmp_path / "m", wheelbase=bad))


def json_with(model_dir, **changes):
    """A copy of a saved model folder with keys of its manifest changed."""
    import json
    import shutil

    dst = model_dir.parent / (model_dir.name + "-changed")
    shutil.rmtree(dst, ignore_errors=True)
    shutil.copytree(model_dir, dst)
    meta = json.loads((dst / "positioner.json").read_text())
    meta.update(changes)
    (dst / "positioner.json").write_text(json.dumps(meta))
    return dst


def _peaked(lag_s, rate=100.0, n=100, height=0.5):
    """An autocorrelation with one peak at ``lag_s`` (and the zero lag)."""
    k = np.arange(n)
    ac = height * np.exp(-0.5 * ((k - lag_s * rate) / 1.5) ** 2)
    ac[0] = 1.0
    return ac


def test_echo_reading_finds_the_peak_and_refuses_what_it_should():
    from strapdown.axle_echo import MIN_LAG_S, echo_reading

    # 2.5 m at 10 m/s: a peak at 0.25 s, read back as 4 Hz
    assert echo_reading(_peaked(0.25), 100.0, 10.5, 1.0, 2.5, 0.05) == pytest.approx(4.0, rel=0.01)
    # no peak where the prediction allows (the speed predicted 16 m/s: 0.156 s +-30 %)
    assert echo_reading(_peaked(0.40), 100.0, 16.0, 1.0, 2.5, 0.05) is None
    # too fast: the lag would lie among the wheel hop's
    assert echo_reading(_peaked(0.10), 100.0, 25.0, 1.0, 2.5, 0.05) is None and 2.5 / 25.0 < MIN_LAG_S
    # a weak peak is no reading; nor is one on the search's lower edge
    assert echo_reading(_peaked(0.25, height=0.1), 100.0, 10.0, 1.0, 2.5, 0.05) is None
    assert echo_reading(_peaked(0.19), 100.0, 10.0, 0.3, 2.5, 0.05) is None
    # unknown speed: the whole range is searched, with the higher threshold
    assert echo_reading(_peaked(0.30, height=0.5), 100.0, 0.0, 15.0, 2.5, 0.05) == pytest.approx(1 / 0.3, rel=0.01)
    assert echo_reading(_peaked(0.30, height=0.25), 100.0, 0.0, 15.0, 2.5, 0.05) is None
    # a speed that is uncertain but known (20 +- 6 m/s after a long straight) keeps its search:
    # the real export rsq_q1-00 at 20 m/s (its echo below MIN_LAG_S) took a body resonance's
    # peak at 0.42 s for the echo and read 5.5 m/s for a minute when 5 m/s counted as unknown
    assert echo_reading(_peaked(0.42, height=0.5), 100.0, 20.0, 6.0, 2.33, 0.03) is None
    assert echo_reading(_peaked(0.42, height=0.5), 100.0, 20.0, 15.0, 2.33, 0.03) == pytest.approx(1 / 0.42, rel=0.01)


def test_echo_update_pulls_the_speed_and_gates_wrong_peaks():
    from strapdown.speed_filter import SpeedFilter

    def filt(v, v_sd):
        f = SpeedFilter(initial_speed_sd=v_sd, wheelbase_prior=(2.5, 0.03))
        f.x[0] = v
        return f

    f = filt(11.0, 1.0)                       # the echo says 10 m/s (0.25 s at 2.5 m)
    assert f.echo_update(_peaked(0.25), 100.0) and 10.0 < f.speed < 11.0 and f.speed_sd < 1.0
    f = filt(11.0, 0.2)                       # sure of 11 m/s: 10 m/s is 5 sigmas off, refused
    assert not f.echo_update(_peaked(0.25), 100.0) and f.speed == 11.0
    f = filt(0.0, 15.0)                       # unknown speed: taken from the echo, linearised there
    # one reading counts as a quarter (the overlap of the windows): sd 0.15 x 2 of the speed
    assert f.echo_update(_peaked(0.25), 100.0) and f.speed == pytest.approx(10.0, abs=1.0) and f.speed_sd < 3.5
    # two hypotheses (a stop weighed against a crawl, SpeedFilter.STOP_PRIOR), 10 and 12 m/s
    # at equal weight: one reading, taken where the mixture allows, weighs them by how well
    # each predicted it. An echo is weak (15 %, and four overlapping windows count as one):
    # after 8 readings of 10 m/s the 12 m/s one weighs 0.26, and the other way round 0.66
    def two():
        f = filt(10.0, 0.8)
        f._alt = (0.5, np.array([12.0, 0.0, 2.5]), np.diag([0.8 ** 2, 0.3 ** 2, 0.03 ** 2]))
        return f

    f = two()
    for _ in range(8):
        assert f.echo_update(_peaked(0.25), 100.0)        # 10 m/s
    assert f._alt[0] < 0.3 and f.speed == pytest.approx(10.0, abs=0.5)
    f = two()
    for _ in range(8):
        assert f.echo_update(_peaked(2.5 / 12.0), 100.0)  # 12 m/s
    assert f._alt[0] > 0.6 and f.speed == pytest.approx(12.0, abs=0.6)
    f.zupt = True                             # standing: nothing to read
    assert not f.echo_update(_peaked(0.25), 100.0)
    assert not SpeedFilter(initial_speed_sd=1.0).echo_update(_peaked(0.25), 100.0)   # no wheelbase state


def test_a_standing_engine_is_no_echo_where_the_speed_is_unknown(rng):
    """A car that stands a few seconds at the start (too short for the detector's run-length
    rule, so the speed stays unknown): its idle firing tone has autocorrelation peaks at every
    multiple of its period, and the broad search takes one for the echo. Where the still test
    passed in the reading's window the broad search is not made; a known speed's is."""
    from strapdown.speed_filter import SpeedFilter

    fs = 100.0
    t = np.arange(0.0, 4.5, 1.0 / fs)
    idle = np.sin(2 * np.pi * 27.0 * t) + 0.1 * rng.normal(size=t.size)    # 810 rpm, 4 cylinders
    (_, ac), = AxleEcho(fs, 1).push(idle)                                   # the 4 s to 4.0 s

    def filt(v, v_sd):
        f = SpeedFilter(initial_speed_sd=v_sd, wheelbase_prior=(2.7, 0.03))
        f.x[0] = v
        return f

    f = filt(0.0, 15.0)
    assert f.echo_update(ac, fs) and f.speed > 4.0          # what the tone was taken for
    f = filt(0.0, 15.0)
    assert not f.echo_update(ac, fs, quiet=True) and f.speed == 0.0 and f.speed_sd == pytest.approx(15.0)
    f = filt(11.0, 1.0)                                     # a known speed: its narrow search stays
    assert f.echo_update(_peaked(0.25), 100.0, quiet=True) and 10.0 < f.speed < 11.0


def _standing_start(rng, fs=100.0, L=2.6, stand_s=2.6):
    """A drive that stands ``stand_s`` with the engine idling (too short for the stationary
    detector's run-length rule), then sets off over a road that two axles meet: time, specific
    force and angular rate in a level phone that faces forward, and the true speed."""
    t = np.arange(0.0, 60.0, 1.0 / fs)
    v = np.where(t < stand_s, 0.0, np.minimum(1.5 * (t - stand_s), 12.0))
    s = np.cumsum(v) / fs
    grid = np.arange(-10.0, s[-1] + 10.0, 0.02)
    road = np.convolve(rng.normal(size=grid.size), np.ones(5) / 5, mode="same")
    z = 0.3 * (np.interp(s, grid, road) + np.interp(s - L, grid, road)) * (v > 0)
    z += 0.05 * np.sin(2 * np.pi * 27.0 * t) + 0.003 * rng.normal(size=t.size)
    acc = np.zeros((t.size, 3))
    acc[:, 0] = np.gradient(v, t) + 0.003 * rng.normal(size=t.size)
    acc[:, 2] = 9.81 + z
    return t, acc, 0.001 * rng.normal(size=(t.size, 3)), v


def test_the_dead_reckoning_tells_the_echo_where_the_car_may_have_stood(rng, monkeypatch):
    """Batch and streaming dead reckoning pass the same readings as quiet (the still test
    passed in their window), and the idle tone of a standing start is not read as a speed."""
    import strapdown.speed_filter as sfm

    fs, L = 100.0, 2.6
    t, acc, gyr, v = _standing_start(rng, fs, L)
    mount = sd.MountingEstimate(np.array([0.0, 0.0, 9.81]), np.eye(3), 0.0, "straights+starts", t.size)
    still = sd.calibrate_stillness(t, acc, gyr)
    calls, orig = [], sfm.SpeedFilter.echo_update

    def spy(self, ac, rate, *, quiet=False):
        calls.append(quiet)
        return orig(self, ac, rate, quiet=quiet)

    monkeypatch.setattr(sfm.SpeedFilter, "echo_update", spy)
    batch = sd.along_route_dead_reckoning(t, acc, gyr, mounting=mount, stillness=still,
                                          wheelbase_prior=(L, 0.03), initial_speed_sd=15.0)
    quiet_batch, calls[:] = list(calls), []
    stream = sd.StreamingAlongRouteDR(fs, mount, stillness=still, wheelbase_prior=(L, 0.03))
    parts = [stream.push(acc[:777], gyr[:777]), stream.push(acc[777:], gyr[777:]), stream.flush()]
    assert calls == quiet_batch and quiet_batch[0] and not any(quiet_batch[6:])
    assert not batch.stationary.any()            # no stop was seen: the speed stayed unknown
    v_s = np.concatenate([p.speed_mps for p in parts])
    t_s = np.concatenate([p.time_s for p in parts])
    # flags given without a stillness model: the still test is made all the same
    given = sd.along_route_dead_reckoning(t, acc, gyr, mounting=mount, wheelbase_prior=(L, 0.03),
                                          stationary=sd.detect_stationary(t, acc, gyr, model=still),
                                          initial_speed_sd=15.0)
    for tt, vv in ((batch.time_s, batch.speed_mps), (t_s, v_s), (given.time_s, given.speed_mps)):
        early = tt < 10.0
        assert np.all(np.abs(vv[early] - np.interp(tt[early], t, v)) < 2.0)
    # below the echo's rate nothing is read, and nothing is kept for it
    low = sd.StreamingAlongRouteDR(25.0, mount, stillness=still, wheelbase_prior=(L, 0.03))
    low.push(acc[::4], gyr[::4])
    assert not low._quiet


def test_auto_takes_one_wheelbase_only_where_the_drives_agree_and_says_why():
    from types import SimpleNamespace

    from fusion import PositionerConfig
    from fusion.speed_scale import (MIN_ECHO_READINGS, ONE_VEHICLE_SD_M, axle_echo_summary, not_one_vehicle,
                                    wheelbase_of)

    one_car = [2.245, 2.335, 2.345, 2.315, 2.315]          # the five real exports (one car)
    assert wheelbase_of(one_car, [159, 138, 277, 93, 220], one_vehicle=True)[0] == pytest.approx(2.311, abs=1e-3)
    fleet = [2.77, 2.62, 2.68, 2.89, 2.87, 2.50]            # simulated cars, one drive each
    assert np.std(fleet) > ONE_VEHICLE_SD_M and wheelbase_of(fleet, [450] * 6, one_vehicle=True) is None
    assert wheelbase_of(fleet, [450] * 6)[1] == pytest.approx(np.std(fleet))    # 'on' takes their mean
    # one drive says nothing of a spread: its value counts only from enough readings (a
    # scooter's drives read 22-36 stray peaks)
    assert wheelbase_of([2.83], [34], one_vehicle=True) is None
    assert wheelbase_of([2.31], [MIN_ECHO_READINGS], one_vehicle=True) == (2.31, 0.03)
    assert wheelbase_of([], [], one_vehicle=True) is None

    def pos(mode, drives, wb):
        p = SimpleNamespace(config=PositionerConfig(axle_echo=mode), wheelbase_prior=lambda: wb)
        if drives is not None:
            p.wheelbase_drives_m_ = np.asarray(drives)
            p.wheelbase_refused_ = not_one_vehicle(drives, [34] * len(drives)) if wb is None else None
        return p

    said = lambda *a: axle_echo_summary(pos(*a))["sentence"]     # noqa: E731
    assert said("off", None, None) == "Axle echo: off."
    assert "read with a wheelbase of 2.31" in said("auto", one_car, (2.311, 0.04))
    assert "above one vehicle's sd" in said("auto", fleet, None)
    assert "the one training drive shows 2.83 m" in said("auto", [2.83], None) and "fewer than" in said(
        "auto", [2.83], None)
    assert "no training drive" in said("auto", [], None)
    assert "the model holds no wheelbase" in said("auto", None, None)        # a loaded model
    assert "the model's wheelbase of 2.31" in said("on", None, (2.31, 0.03))


def test_the_axle_echo_option_of_the_command_line():
    from fusion.__main__ import build_parser

    ap = build_parser()
    assert ap.parse_args(["train", "--out", "m", "a.zip"]).axle_echo == "auto"
    assert ap.parse_args(["train", "--axle-echo", "off", "--out", "m", "a.zip"]).axle_echo == "off"
    # a mode is needed: the recording that follows is not taken for one
    with pytest.raises(SystemExit):
        ap.parse_args(["train", "--axle-echo", "a.zip", "--out", "m"])
