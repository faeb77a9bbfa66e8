import subprocess
import sys

import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

import strapdown as sd
from fusion.sim import make_campaign
from fusion.sim.driver import draw_driver, draw_traffic
from fusion.sim.drive import simulate_drive
from fusion.sim.geometry import city_route, geometry_of
from fusion.sim.phone import ERROR_FREE, Mounting, draw_phone
from fusion.sim.road import VerticalProfile, draw_vertical_profile, iso8608_profile, make_road
from fusion.sim.vehicle import (_discretise, _run, _second_order_to_ss, draw_car, quarter_car_modes,
                                quarter_car_transfer)

from .conftest import require_gyor, tiny_scenario

# Ulsoy, Peng & Cakmakci quarter car (SIMULATION_FACTS.md §2): body 1.19 Hz, wheel hop 12.0 Hz
QC = dict(m_s=410.0, m_u=45.0, k_s=25.5e3, c_s=1.84e3, k_t=230e3)


def test_quarter_car_modes_match_the_reference():
    body, hop = quarter_car_modes(**QC)
    assert body == pytest.approx(1.19, abs=0.02)
    assert hop == pytest.approx(12.0, abs=0.1)


@pytest.mark.parametrize("f_hz", [0.8, 1.2, 3.0, 11.0, 20.0])
def test_quarter_car_response_matches_its_transfer_function(f_hz):
    m_s, m_u, k_s, c_s, k_t = (QC[k] for k in ("m_s", "m_u", "k_s", "c_s", "k_t"))
    M = np.diag([m_s, m_u])
    C = np.array([[c_s, -c_s], [-c_s, c_s]])
    K = np.array([[k_s, -k_s], [-k_s, k_s + k_t]])
    Bf = np.array([[0.0], [k_t]])
    A, B = _second_order_to_ss(M, C, K, Bf)
    fs = 2000.0
    Ad, Bd = (np.ascontiguousarray(m) for m in _discretise(A, B, 1 / fs))
    t = np.arange(0, 30.0, 1 / fs)
    r = 0.01 * np.sin(2 * np.pi * f_hz * t)
    x = _run(Ad, Bd, r[:, None])
    acc = (A @ x.T + B @ r[None, :]).T[:, 2]   # body acceleration
    late = t > 20
    amp = np.sqrt(2) * np.std(acc[late])
    assert amp / 0.01 == pytest.approx(abs(quarter_car_transfer(f_hz, **QC)), rel=0.02)


def test_iso8608_slope_and_level():
    rng = np.random.default_rng(0)
    z = iso8608_profile(2 ** 18, 0.05, 256e-6, rng)  # class C
    f, p = signal.welch(z, fs=20.0, nperseg=8192)
    m = (f > 0.05) & (f < 5.0)
    slope = np.polyfit(np.log(f[m]), np.log(p[m]), 1)[0]
    assert slope == pytest.approx(-2.0, abs=0.05)
    level = np.exp(np.mean(np.log(p[m]) + 2.0 * np.log(f[m] / 0.1)))   # Gd(n0) from the fit
    assert level == pytest.approx(256e-6, rel=0.25)


def test_road_is_fixed_per_route_and_varies_across_the_lane():
    r1 = make_road(500.0, np.random.default_rng(4))
    r2 = make_road(500.0, np.random.default_rng(4))
    np.testing.assert_array_equal(r1.z_m, r2.z_m)
    # the long waves are shared across the lane; a band decorrelates over a lateral distance
    # in proportion to its wavelength (an isotropic surface): 1-3 cycles/m are as unlike
    # 0.2 m apart as 0.3-1 cycles/m are 0.5 m apart, and both are unlike at 1.5 m
    assert np.corrcoef(r1.z_m[20], r1.z_m[21])[0, 1] > 0.95

    def band_corr(lo, hi, k):
        sos = signal.butter(2, [lo, hi], btype="band", fs=1.0 / r1.dx_m, output="sos")
        b = signal.sosfiltfilt(sos, r1.z_m, axis=1)
        return np.corrcoef(b[20], b[20 + k])[0, 1]

    assert band_corr(0.3, 1.0, 1) > 0.8 and band_corr(1.0, 3.0, 1) < band_corr(0.3, 1.0, 1) - 0.1
    assert band_corr(1.0, 3.0, 2) < 0.5 and band_corr(0.3, 1.0, 5) < 0.5
    assert band_corr(0.3, 1.0, 15) < 0.2 and band_corr(1.0, 3.0, 15) < 0.2


@pytest.mark.parametrize("hilly", [False, True])
def test_exact_kinematics_with_the_error_model_off(hilly):
    # with a grade too (a 1.5 % sd here): the free inertial solution, from the phone's
    # samples alone, climbs and descends with the road (the samples carry the vehicle's
    # climb, not only its pitch)
    rng = np.random.default_rng(11)
    route, inter = city_route(rng, 800.0)
    geom = geometry_of(route, intersections_m=inter)
    road = make_road(route.length_m, rng, intersections_m=inter)
    if hilly:
        import dataclasses

        road = dataclasses.replace(road, vertical=draw_vertical_profile(route.length_m, np.random.default_rng(3),
                                                                        grade_sd=0.015))
    traffic = draw_traffic(geom, rng)
    phone = draw_phone(rng, 200.0)
    import dataclasses

    phone = dataclasses.replace(phone, **ERROR_FREE, rate_hz=200.0)
    mount = Mounting(Rotation.from_euler("xyz", [0.3, -0.2, 1.0]))  # rigid holder
    drive = simulate_drive(geom, road, traffic, draw_car(rng), draw_driver(rng), phone, mount, rng)
    rec, truth = drive.recording, drive.truth
    imu = rec.aligned(200.0, t1_s=60.0)  # an ideal phone samples both streams on one clock
    t = imu.time_s
    lat0 = np.radians(np.interp(t[0], truth.time_s, truth.lat_deg))
    lon0 = np.radians(np.interp(t[0], truth.time_s, truth.lon_deg))
    tr = sd.mechanize(t, imu.gyro_b, imu.accel_b, lat0_rad=lat0, lon0_rad=lon0, h0_m=1.0,
                      attitude0=Rotation.from_quat(drive.meta["quat_nb0"]))
    e, nn = route.to_enu(np.degrees(tr.lat_rad), np.degrees(tr.lon_rad))
    et, nt = route.to_enu(np.interp(t, truth.time_s, truth.lat_deg), np.interp(t, truth.time_s, truth.lon_deg))
    travelled = np.interp(t[-1], truth.time_s, truth.s_m)
    assert travelled > 150.0  # it drives, not only waits at a light
    # the truth file holds 10 Hz positions (interpolated here): a metre over 60 s of driving
    assert np.hypot(e - et, nn - nt).max() < 1.0
    up = 1.0 + (road.vertical.elevation(np.interp(t, truth.time_s, truth.s_m)) if hilly else 0.0)
    if hilly:
        assert np.ptp(up) > 1.0          # this stretch climbs or descends by metres
    assert np.abs(tr.h_m - up).max() < 0.5   # (measured 0.21 m, flat or not; without the climb 4.8 m)


def test_a_grade_leaks_gravity_into_the_forward_force():
    # a steady 4 % climb: the vehicle pitches nose up by atan(0.04), so the forward specific
    # force reads the acceleration plus g sin(atan 0.04) = 0.39 m/s², and GNSS sees the climb
    import dataclasses

    rng = np.random.default_rng(5)
    route, inter = city_route(rng, 800.0)
    geom = geometry_of(route, intersections_m=inter)
    flat = make_road(route.length_m, rng, intersections_m=inter)
    traffic = draw_traffic(geom, rng)
    phone = dataclasses.replace(draw_phone(rng, 100.0), **ERROR_FREE, rate_hz=100.0)
    car, driver = draw_car(rng), draw_driver(rng)
    ramp = VerticalProfile(1.0, 0.04 * np.arange(int(route.length_m) + 2))
    assert ramp.grade(100.0) == pytest.approx(0.04) and ramp.elevation(100.0) == pytest.approx(4.0)
    lean = {}
    for name, road in (("flat", flat), ("climb", dataclasses.replace(flat, vertical=ramp))):
        drive = simulate_drive(geom, road, traffic, car, driver, phone, Mounting(Rotation.identity()),
                               np.random.default_rng(9))
        rec, truth = drive.recording, drive.truth
        imu = rec.aligned(100.0)
        v = np.interp(imu.time_s, truth.time_s, truth.speed_mps)
        sos = signal.butter(2, 0.5, fs=100.0, output="sos")
        a_f = signal.sosfiltfilt(sos, imu.accel_b[:, 0])
        dv = signal.sosfiltfilt(sos, np.gradient(v, imu.time_s))
        moving = v > 2.0
        lean[name] = float(np.median((a_f - dv)[moving]))
        if name == "climb":
            g = rec.gnss
            up = np.interp(g.time_s, truth.time_s, truth.s_m) * 0.04 + 1.0
            assert np.median(np.abs(g.height_m - up)) < 4.0      # the 3 m GNSS noise, no bias
    assert lean["flat"] == pytest.approx(0.0, abs=0.03)
    assert lean["climb"] == pytest.approx(9.81 * np.sin(np.arctan(0.04)), abs=0.03)


def test_the_slow_forward_error_measures_a_grade_that_changes_between_blocks():
    # a constant 10 m/s past grades of +-1 % that alternate every 30 s block: the forward force
    # reads g sin(grade) more than the GNSS speed's (zero) derivative, so the blocks' means
    # spread by about g x 1 % (a little less: the 0.1 Hz low-pass smooths the steps); a level
    # road reads nothing; without GNSS speed, NaN
    from fusion.io.recording import GnssTrack
    from fusion.sim.realism import slow_forward_error

    t = np.arange(0.0, 600.0, 0.01)
    grade = np.where((t // 30) % 2 == 0, 0.01, -0.01)
    tg = np.arange(0.0, 600.0, 1.0)
    nan = np.full(tg.size, np.nan)
    lat, lon = np.full(tg.size, 47.0), np.full(tg.size, 17.0)
    gnss = GnssTrack(tg, lat, lon, nan, np.full(tg.size, 10.0), nan, np.full(tg.size, 3.0), nan)
    spread = slow_forward_error(t, 9.81 * np.sin(np.arctan(grade)), gnss)
    assert 0.07 < spread < 0.0981
    assert slow_forward_error(t, np.zeros_like(t), gnss) == pytest.approx(0.0, abs=1e-9)
    still = GnssTrack(tg, lat, lon, nan, nan, nan, np.full(tg.size, 3.0), nan)
    assert np.isnan(slow_forward_error(t, np.zeros_like(t), still))


def test_campaign_is_reproducible(tmp_path):
    a = make_campaign(tiny_scenario(), tmp_path / "a", seed=5, n_drives=2, progress=False)
    b = make_campaign(tiny_scenario(), tmp_path / "b", seed=5, n_drives=2, progress=False, n_jobs=2)
    for d in a.drives:
        for f in ("Accelerometer.csv", "Gyroscope.csv", "Location.csv"):
            assert (a.root / d.export / f).read_bytes() == (b.root / d.export / f).read_bytes()
    c = make_campaign(tiny_scenario(), tmp_path / "c", seed=6, n_drives=1, progress=False)
    assert (c.root / c.drives[0].export / "Gyroscope.csv").read_bytes() != \
        (a.root / a.drives[0].export / "Gyroscope.csv").read_bytes()


def test_campaign_layout_and_truth(tiny_campaign):
    c = tiny_campaign
    assert len(c.drives) == 9
    assert {d.split for d in c.drives} == {"train", "val", "test"}
    assert len({d.dialect for d in c.drives}) == 5   # every phyphox dialect is exercised
    rec = c.recording(c.drives[0])
    tr = c.truth(c.drives[0])
    assert rec.accel_rate_hz == pytest.approx(100.0, rel=0.01)
    assert tr.s_m[-1] == pytest.approx(c.route.length_m, abs=2.0)
    assert np.all(np.diff(tr.s_m) >= -1e-9)
    g = rec.gnss
    s_gnss = c.route.project(g.lat_deg, g.lon_deg, continuous=True).s_m
    err = s_gnss - np.interp(g.time_s, tr.time_s, tr.s_m)
    assert np.median(np.abs(err)) < 10.0   # metres of GNSS noise, not more


def test_simulated_segments_are_learnable_but_not_easy(tiny_campaign):
    # A forest on each window's mean and std (the realism benchmark's difficulty check),
    # trained on the train and validation drives of two cars: the held-out drives of those
    # cars must be told apart well above chance but far from perfectly (the simulator is no
    # easy mode), and a third, unseen car worse than the seen ones yet still above chance
    # (the road, not only the car, sets the vibration). Measured on tiny campaigns of seeds
    # 3 / 4 / 5: seen cars 0.54 / 0.63 / 0.70, unseen car 0.22 / 0.39 / 0.33, chance 0.14.
    from sklearn.ensemble import RandomForestClassifier

    c, n = tiny_campaign, 7
    X, y, veh, split = [], [], [], []
    for d in c.drives:
        rec, tr = c.recording(d), c.truth(d)
        p = sd.preprocess(rec)
        s = np.interp(0.5 * (p.t_start_s + p.t_end_s), tr.time_s, tr.s_m)
        X.append(np.concatenate([p.windows.mean(1), p.windows.std(1)], axis=1))
        y.append(c.route.segment_of(s, n))
        veh += [d.vehicle] * s.size
        split += [d.split] * s.size
    X, y, veh, split = np.concatenate(X), np.concatenate(y), np.array(veh), np.array(split)
    unseen = veh == sorted(set(veh))[-1]
    train, seen_test = ~unseen & (split != "test"), ~unseen & (split == "test")
    rf = RandomForestClassifier(100, random_state=0, n_jobs=2).fit(X[train], y[train])
    acc_seen = np.mean(rf.predict(X[seen_test]) == y[seen_test])
    acc_unseen = np.mean(rf.predict(X[unseen]) == y[unseen])
    chance = 1.0 / n
    assert 2.5 * chance < acc_seen < 0.9
    assert 1.25 * chance < acc_unseen < acc_seen - 0.1


def test_cli(tmp_path):
    out = subprocess.run([sys.executable, "-m", "fusion.sim", "--scenario", "car-quick", "--drives", "1",
                          "--out", str(tmp_path), "--quiet"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "1 drives of 1500 m" in out.stdout
    assert len(list(tmp_path.glob("*/drives/*/Accelerometer.csv"))) == 1


def test_user_route_file(tmp_path):
    import pymap3d

    lat, lon, _ = pymap3d.enu2geodetic(np.array([0.0, 300.0, 300.0]), np.array([0.0, 0.0, 250.0]), 0.0,
                                       47.68, 17.65, 0.0)
    f = tmp_path / "my.csv"
    f.write_text("lat,lon\n" + "\n".join(f"{a},{b}" for a, b in zip(lat, lon)))
    from fusion import Route

    c = make_campaign(tiny_scenario(), tmp_path / "c", seed=1, n_drives=1, route=Route.from_file(f),
                      progress=False)
    assert c.route.length_m == pytest.approx(550.0, abs=1.0)
    assert c.truth(c.drives[0]).s_m[-1] == pytest.approx(550.0, abs=2.0)


def test_realism_method_reproduces_the_real_figures():
    root = require_gyor()
    from fusion import read_phyphox
    from fusion.sim.realism import realism_figures

    # figures published in shared/data/phyphox-car-gyor/README.md
    expect = {"rsq_q1-00": (0.31, 0.18, 0.10, 0.20, 1.2), "rsq_q3-01": (0.82, 0.35, 0.48, 0.57, 3.4)}
    for name, (vr, b1, b2, b3, peak) in expect.items():
        f = realism_figures(read_phyphox(root / name))
        assert f.vertical_rms == pytest.approx(vr, abs=0.01)
        np.testing.assert_allclose(f.band_rms, (b1, b2, b3), atol=0.01)
        assert f.psd_peak_hz == pytest.approx(peak, abs=0.1)


def test_detour_drive_leaves_the_route_and_comes_back():
    from fusion.sim.campaign import campaign_world
    from fusion.sim.detour import simulate_detour, straight_stretches

    w = campaign_world(tiny_scenario(), seed=3)
    starts = straight_stretches(w.route, 120.0, margin_m=100.0)
    assert starts.size
    d = simulate_detour(w, 0, np.random.default_rng(1), leave_m=float(starts[0]), across_m=80.0, side_m=60.0)
    assert d.rejoin_m == pytest.approx(d.leave_m + 80.0 + 40.0)
    # round the block: two sides, the far street and four quarter circles of 10 m
    assert d.detour_m == pytest.approx(2 * 60.0 + 80.0 + 2 * np.pi * 10.0, abs=3.0)
    off = ~d.on_route
    assert off.any() and np.all(np.isnan(d.truth.s_m[off])) and np.all(np.isfinite(d.truth.s_m[~off]))
    assert np.all(np.diff(d.truth.s_m[~off]) >= -1e-9)
    # the truth's positions: on the route while on it (the lane's offset), up to the block's
    # depth away from it while off it
    dist = np.abs(w.route.project(d.truth.lat_deg, d.truth.lon_deg).offset_m)
    assert np.max(dist[~off]) < 3.0
    assert np.max(dist[off]) == pytest.approx(60.0 + 2 * 10.0, abs=3.0)   # and two corner radii
    s_back = d.truth.s_m[np.flatnonzero(off)[-1] + 1]
    assert s_back == pytest.approx(d.rejoin_m, abs=2.0)
    t0, t1 = d.off_s
    assert 10.0 < t1 - t0 < 120.0
    # the phone's GNSS shows it too
    g = d.recording.gnss
    far = np.abs(w.route.project(g.lat_deg, g.lon_deg).offset_m) > 30.0
    # most fixes while round the block lie far from the route (a multipath burst elsewhere
    # may too: the simulated GNSS has them, so not every far fix is the detour's)
    deep = (g.time_s > t0 + 8.0) & (g.time_s < t1 - 8.0)
    assert deep.sum() >= 5 and np.mean(far[deep]) > 0.5
    assert np.mean(far[~deep]) < 0.2
    # the path's grade: the route's up to the junction and from the rejoin (shifted by the
    # detour's extra length), one street of constant grade between, no step anywhere
    from fusion.sim.detour import _path_road

    v = w.road.vertical
    p = _path_road(w.road, 200.0, 320.0, 400.0, np.random.default_rng(0)).vertical
    extra = 400.0 - 120.0
    for s_old in (50.0, 199.0, 330.0, 500.0):
        s_new = s_old if s_old < 200.0 else s_old + extra
        assert p.elevation(s_new) == pytest.approx(v.elevation(s_old), abs=0.02)
    assert p.elevation(600.0) == pytest.approx(v.elevation(320.0), abs=0.02)
    inside = p.grade(np.arange(205.0, 595.0, 10.0))
    assert np.ptp(inside) < 1e-9 and np.max(np.abs(np.diff(p.elevation(np.arange(0.0, 900.0))))) < 0.1
    with pytest.raises(ValueError, match="straight"):
        bad = [a for a in np.arange(100.0, 500.0, 10.0) if a not in set(straight_stretches(w.route, 120.0, margin_m=50.0))]
        simulate_detour(w, 0, np.random.default_rng(1), leave_m=float(bad[0]), across_m=80.0, side_m=60.0)


def test_a_simulated_scooter_reads_as_a_phone_on_a_handlebar_would(tmp_path):
    # before SIM_VERSION 8 the simulated scooter's vertical vibration was 6.9-11.4 m/s² RMS
    # on scooter-quick and up to 17 on other roads, and the reader, which judged the unit by
    # the samples' median magnitude (15-33 m/s²), refused its exports. Since: the rider's
    # hands damp the frame's pitch, paving joints are grooves of their real cross-section,
    # and the reader judges the unit by the gravity of one-second means. Measured on this
    # campaign: the reader accepts every drive, gravity 9.8 m/s²; vertical RMS 1.5-12.5 m/s²
    # over three road seeds (the upper end on block paving), mostly 10-30 Hz
    from fusion.io.plausibility import _gravity_magnitude
    from fusion.sim.campaign import Scenario
    from fusion.sim.realism import realism_figures

    camp = make_campaign(Scenario("tiny-scooter", "scooter", 300.0, (3,), (200.0,), (0,)), tmp_path,
                         seed=1, progress=False, n_jobs=1)
    for d in camp.drives:
        rec = camp.recording(d)           # the reader's plausibility checks are on
        assert _gravity_magnitude(rec.accel_time_s, rec.accel_b) == pytest.approx(9.81, abs=0.3)
        f = realism_figures(rec)
        assert 1.0 <= f.vertical_rms <= 15.0
        assert f.band_rms[2] > 3.0 * f.band_rms[0]   # a stiff small-wheeled frame: 10-30 Hz above 0.5-3 Hz


def test_cache_key_follows_the_simulator_source(monkeypatch):
    # a changed constant of the simulator (without a SIM_VERSION bump) must not reuse old drives
    import fusion.sim.campaign as camp

    sc = tiny_scenario()
    a = camp._key(sc, 0, None, None)
    assert a == camp._key(sc, 0, None, None) and a.startswith("tiny-s0-")
    monkeypatch.setattr(camp, "_source_digest", lambda: "another")
    assert camp._key(sc, 0, None, None) != a
