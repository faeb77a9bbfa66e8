import numpy as np
import pymap3d
import pytest
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

import strapdown as sd
from strapdown.speed_filter import UNKNOWN_SPEED_SD

DEG = sd.DEG
LAT0, LON0 = 47.68 * DEG, 17.65 * DEG


def _sensed(rng, acc, gyr, v):
    """The ideal samples as a phone senses them: noise and turn-on bias, plus road vibration
    that grows with speed (what tells a rolling wheel from a stop)."""
    acc = acc + rng.normal(0, 0.05, acc.shape) + [0.03, -0.02, 0.04]
    acc = acc + rng.normal(0, 1.0, acc.shape) * (0.15 * np.tanh(v) + 0.03 * v)[:, None]
    gyr = gyr + rng.normal(0, 0.003, gyr.shape) + [0.002, -0.001, 0.0015]
    gyr = gyr + rng.normal(0, 1.0, gyr.shape) * (0.01 * np.tanh(v) + 0.003 * v)[:, None]
    return acc, gyr


def _stop_and_go(t, rate, mean, swing, period_s, stop_s):
    """A speed that swings by ``swing`` about ``mean`` over ``period_s`` and stops for the
    first ``stop_s`` of every 100 s (and the first 5 s), smoothed over 2 s, m/s."""
    v = mean + swing * np.sin(2 * np.pi * t / period_s)
    v = np.where((t % 100) < stop_s, 0.0, v)
    v[t < 5] = 0.0
    return gaussian_filter1d(v, 2.0 * rate)


def _path(v, yaw_rate, dt):
    """The heading and the geodetic track (lat, lon, h; rad, rad, m) of a drive at speed
    ``v`` turning at ``yaw_rate``, from (LAT0, LON0)."""
    yaw = np.cumsum(yaw_rate) * dt
    e, n = np.cumsum(v * np.cos(yaw)) * dt, np.cumsum(v * np.sin(yaw)) * dt
    return yaw, pymap3d.enu2geodetic(e, n, 0.0, LAT0, LON0, 0.0, deg=False)


def _drive(rng, *, T=400.0, rate=100.0, mount_rpy=(0.05, -0.6, 2.0), noise=True):
    """A car drive with stops and turns, its phone mounted at ``mount_rpy`` (vehicle -> phone)."""
    dt = 1.0 / rate
    t = np.arange(0.0, T, dt)
    v = _stop_and_go(t, rate, 10.0, 4.0, 50.0, 12.0)
    # left and right turns alike at every speed: braking and turning do not correlate
    yaw_rate = 0.2 * np.sin(2 * np.pi * t / 20) * np.tanh(v / 2)
    yaw, (lat, lon, h) = _path(v, yaw_rate, dt)
    r_nv = Rotation.from_euler("z", yaw[:, None])
    r_vb = Rotation.from_euler("ZYX", mount_rpy[::-1])
    imu = sd.imu_from_trajectory(t, lat, lon, h, r_nv * r_vb)
    acc, gyr = imu.accel_b, imu.gyro_b
    if noise:
        acc, gyr = _sensed(rng, acc, gyr, v)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])
    return t, acc, gyr, v, dist, (lat, lon, h), yaw


def test_stationary_detection(rng):
    t, acc, gyr, v, *_ = _drive(rng)
    st = sd.detect_stationary(t, acc, gyr)
    assert np.mean(st[v < 0.05]) > 0.8
    assert np.mean(st[v > 2.0]) < 0.02


@pytest.mark.parametrize("sway_rms", [0.04, 0.03])
def test_a_riders_sway_at_rest_does_not_hide_the_stops(rng, sway_rms):
    # a rider sways the handlebar at rest: slow rotation (1-2 Hz) of 0.04 rad/s rms, above
    # the gyroscope's cap, and the gravity it tilts into the accelerometer. The plain test
    # never passes; the high-passed rotation finds the stops, and never while rolling. At
    # 0.03 rad/s rms the quietest windows' floor lies just under the cap, whose threshold
    # (the cap, not three times the floor) then passes hardly any rest window either: the
    # simulated scooter's test drives d031 and d059 (floors 0.030 and 0.030 rad/s) saw none
    # of their stops until the switch was made at three times the floor above the cap
    t, acc, gyr, v, *_ = _drive(rng, T=300.0)
    st0 = sd.detect_stationary(t, acc, gyr)
    assert not sd.calibrate_stillness(t, acc, gyr).sway          # a car is never switched
    ph = rng.uniform(0, 2 * np.pi, (3, 2))
    rate = np.zeros((t.size, 3))
    for k, f in enumerate((1.0, 1.4, 2.0)):
        rate[:, :2] += np.sin(2 * np.pi * f * t[:, None] + ph[k]) * [1.0, 0.7]
    rate *= sway_rms / np.sqrt(np.mean(np.sum(rate ** 2, axis=1)))
    tilt = np.cumsum(rate, axis=0) / 100.0
    tilt -= gaussian_filter1d(tilt, 300.0, axis=0)               # the rider sways about upright
    g = 9.81
    acc_s = acc + g * np.column_stack([tilt[:, 1], -tilt[:, 0], np.zeros(t.size)])
    gyr_s = gyr + rate
    model = sd.calibrate_stillness(t, acc_s, gyr_s)
    assert model.sway and (model.gyro_floor > 0.03 if sway_rms > 0.03 else 0.01 < model.gyro_floor < 0.03)
    # at 8 Hz the high-pass (at 0.4 of the rate) would reach into the sway itself: not switched
    assert not sd.calibrate_stillness(t[::12], acc_s[::12], gyr_s[::12]).sway
    st = sd.detect_stationary(t, acc_s, gyr_s, model=model)
    assert np.mean(st[v < 0.05]) > 0.8 and np.mean(st[v > 1.0]) < 0.01
    assert np.mean(st == st0) > 0.97                            # as the unswayed drive
    plain = model._replace(gyro_hp_tol=float("nan"))
    assert np.mean(sd.detect_stationary(t, acc_s, gyr_s, model=plain)[v < 0.05]) < 0.05
    # the streaming detector judges alike
    s = sd.StreamingAlongRouteDR(100.0, sd.estimate_mounting_yaw(t, acc_s, gyr_s), t0_s=t[0], stillness=model)
    outs = [s.push(acc_s[i:i + 777], gyr_s[i:i + 777]) for i in range(0, t.size, 777)] + [s.flush()]
    ts = np.concatenate([o.time_s for o in outs])
    flags = np.concatenate([o.stationary for o in outs])
    vt = np.interp(ts, t, v)
    assert flags[vt < 0.05].mean() > 0.5 and not flags[vt > 1.0].any()


def test_mounting_yaw_from_turns(rng):
    t, acc, gyr, *_ = _drive(rng, mount_rpy=(0.05, -0.6, 2.0))
    m = sd.estimate_mounting_yaw(t, acc, gyr)
    assert m.method == "straights+turns"
    # the phone's yaw in the vehicle is 2.0 rad: the vehicle's forward axis is at -2.0 in l
    # (only the yaw of l relative to b is defined by roll/pitch levelling; compare via mat_vb)
    r_vb = Rotation.from_euler("ZYX", [2.0, -0.6, 0.05])
    fwd_b_true = r_vb.inv().apply([1.0, 0.0, 0.0])
    fwd_b_est = m.mat_vb.T @ np.array([1.0, 0.0, 0.0])
    horiz_true = fwd_b_true - np.dot(fwd_b_true, m.gravity_b) * m.gravity_b / 9.81 ** 2
    ang = np.arccos(np.clip(np.dot(horiz_true / np.linalg.norm(horiz_true), fwd_b_est), -1, 1))
    assert ang < 2.0 * DEG


def test_along_route_beats_free_inertial(rng):
    t, acc, gyr, v, dist, (lat, lon, h), yaw = _drive(rng)
    ar = sd.along_route_dead_reckoning(t, acc, gyr)
    err_ar = np.abs(ar.distance_m - dist)
    tr = sd.free_inertial(t, acc, gyr, lat0_rad=LAT0, lon0_rad=LON0, h0_m=0.0,
                          heading0_rad=np.pi / 2 - yaw[0])
    e, n, _ = pymap3d.geodetic2enu(tr.lat_rad, tr.lon_rad, tr.h_m, lat, lon, h, deg=False)
    err_free = np.hypot(e, n)
    # With a biased phone IMU free integration runs away (tens of metres per minute and
    # growing quadratically); the along-route filter stays within a few percent of distance.
    assert err_free[-1] > 300.0
    assert err_ar[-1] < 0.05 * dist[-1]
    assert np.mean(err_ar) < 0.2 * np.mean(err_free)
    assert np.all(ar.speed_mps >= 0)


def test_free_inertial_without_errors_is_exact(rng):
    t, acc, gyr, v, dist, (lat, lon, h), yaw = _drive(rng, noise=False, T=120.0)
    tr = sd.free_inertial(t, acc, gyr, lat0_rad=LAT0, lon0_rad=LON0, h0_m=0.0,
                          heading0_rad=np.pi / 2 - yaw[0], with_height=True)
    e, n, _ = pymap3d.geodetic2enu(tr.lat_rad, tr.lon_rad, tr.h_m, lat, lon, h, deg=False)
    # residual only from the mounting yaw estimate (about a tenth of a degree)
    assert np.hypot(e, n).max() < 0.01 * dist[-1] + 1.0


def test_along_route_recording_started_while_driving(rng):
    # a recording cut in the middle of a drive: no stop at its start. Assuming rest there
    # made the first turn's speed look like a huge accelerometer bias (seen on a real
    # phyphox export, rsq_q2-00: 80 m/s median speed); the default now trusts the turns.
    t, acc, gyr, v, _, _, _ = _drive(rng, T=200.0)
    k = (t >= 20.0) & (t < 100.0)   # moving at 20 s; the next stop starts at 100 s
    assert v[k][0] > 5.0
    t, acc, gyr, v = t[k], acc[k], gyr[k], v[k]
    auto = sd.along_route_dead_reckoning(t, acc, gyr)
    rest = sd.along_route_dead_reckoning(t, acc, gyr, initial_speed_sd=0.1)
    assert not auto.stationary[:100].any()
    late = t > t[0] + 30.0
    err_auto = np.mean(np.abs(auto.speed_mps[late] - v[late]))
    err_rest = np.mean(np.abs(rest.speed_mps[late] - v[late]))
    assert err_auto < 1.5
    assert err_auto < 0.5 * err_rest


def test_a_turn_speed_is_read_only_where_the_lateral_force_shows_a_turn(monkeypatch):
    # A phone on a scooter's handlebar turns with the steering: its wobble gives yaw rates of
    # 0.1-0.2 rad/s at no lateral force. With the speed not yet known (no stop seen), such
    # readings must not pull it to zero; a real turn at the same yaw rate still reads.
    from strapdown.speed_filter import SpeedFilter

    def run(a_lat, yaw_rate, n=40):
        kf = SpeedFilter(initial_speed_sd=15.0)
        kf.x[0] = 7.0
        for _ in range(n):
            v, v_sd = kf.step(0.05, 0.0, False, a_lat, yaw_rate)
        return v, v_sd

    v, v_sd = run(0.02, 0.17)                    # wobble: a_lat / yaw_rate would say 0.12 m/s
    assert v == pytest.approx(7.0, abs=0.2) and v_sd > 10.0
    v, v_sd = run(7.0 * 0.17, 0.17)              # a turn of 7 m/s at the same yaw rate
    assert v == pytest.approx(7.0, abs=0.2) and v_sd < 3.0
    monkeypatch.setattr(SpeedFilter, "NHC_MIN_LAT_MPS2", 0.0)
    v, _ = run(0.02, 0.17)                       # without the gate the wobble stops it
    assert v < 1.0


def test_a_short_quiet_spell_at_an_unknown_speed_is_no_stop():
    # Smooth, low-rate input: cruising on a smooth road looks as still as standing for a
    # second or two. Where the speed is unknown (no stop or turn yet) and the vehicle has
    # moved, a stillness flag is believed only once it has lasted STOP_CONFIRM_S; a vehicle
    # that has not moved since the start (parked there) stops at once.
    from strapdown.speed_filter import SpeedFilter

    dt = 0.05

    def run(accel_s, still_s):
        kf = SpeedFilter(initial_speed_sd=15.0)
        for _ in range(int(accel_s / dt)):          # sets off (1 m/s²): the speed stays unknown
            kf.step(dt, 1.0, False, 0.0, 0.0)
        applied = []
        for _ in range(int(round(still_s / dt))):   # then a quiet spell
            kf.step(dt, 0.0, True, 0.0, 0.0)
            applied.append(kf.zupt)
        return kf, np.array(applied)

    kf, applied = run(4.0, 2.0)                      # moved 4 m/s, 2 s quiet: no stop
    assert not applied.any() and kf.speed_sd > SpeedFilter.CONFIRM_ABOVE_SD_MPS
    kf, applied = run(4.0, 4.0)                      # 4 s quiet: a stop, from STOP_CONFIRM_S on
    first = int(np.argmax(applied))
    assert applied[-1] and first * dt == pytest.approx(SpeedFilter.STOP_CONFIRM_S, abs=2 * dt)
    assert kf.speed == pytest.approx(0.0, abs=0.05) and kf.speed_sd < 0.1
    kf, applied = run(0.0, 1.0)                      # never moved: stops at once
    assert applied.all() and kf.speed_sd < 0.1
    # a known speed is gated as before: a quiet spell right away is a stop where the speed is
    # low (1.8 m/s here, moved: beyond STOP_CONFIRM_MOVE_MPS)
    kf = SpeedFilter(initial_speed_sd=1.0)
    for _ in range(int(4.0 / dt)):
        kf.step(dt, 0.45, False, 0.0, 0.0)
    assert kf._moved and kf.speed_sd < SpeedFilter.CONFIRM_ABOVE_SD_MPS
    kf.step(dt, 0.0, True, 0.0, 0.0)
    assert kf.zupt
    # a dead reckoning started again mid-drive (a remount, a wrong sign) may be moving: it waits
    kf = SpeedFilter(initial_speed_sd=15.0, may_be_at_rest=False)
    applied = []
    for _ in range(int(2.0 / dt)):
        kf.step(dt, 0.0, True, 0.0, 0.0)
        applied.append(kf.zupt)
    assert not any(applied)


def test_the_speed_filter_says_whether_the_drive_began_at_rest_and_takes_a_prior_bias():
    from strapdown.speed_filter import SpeedFilter

    dt = 0.05
    kf = SpeedFilter(initial_speed_sd=15.0)
    assert kf.began_at_rest is None
    for _ in range(20):                    # standing from the start
        kf.step(dt, 0.0, True, 0.0, 0.0)
    assert kf.began_at_rest is True
    for f in (2.0, -2.0):                  # sets off, slows down, stops: the start stays what it was
        for _ in range(100):
            kf.step(dt, f, False, 0.0, 0.0)
    for _ in range(40):
        kf.step(dt, 0.0, True, 0.0, 0.0)
    assert kf.zupt and kf._moved and kf.began_at_rest is True
    kf = SpeedFilter(initial_speed_sd=15.0)
    for f in (2.0, -2.0):                  # moving first (up to 10 m/s and down): then a stop
        for _ in range(100):
            kf.step(dt, f, False, 0.0, 0.0)
    for _ in range(100):
        kf.step(dt, 0.0, True, 0.0, 0.0)
    assert kf.zupt and kf.began_at_rest is False
    # a prior bias: the speed integrates the force less it (its sd is INITIAL_BIAS_SD still)
    for b in (0.0, -0.3):
        kf = SpeedFilter(initial_speed_sd=0.1, initial_bias=b)
        assert kf.bias == b and kf.bias_sd == pytest.approx(SpeedFilter.INITIAL_BIAS_SD)
        for _ in range(200):
            kf.step(dt, 1.0, False, 0.0, 0.0)
        assert kf.speed == pytest.approx(10.0 * (1.0 - b), rel=1e-6)
    with pytest.raises(ValueError, match="initial bias"):
        SpeedFilter(initial_speed_sd=1.0, initial_bias=float("nan"))


def test_a_stop_at_a_crawl_is_weighed_against_creeping(monkeypatch):
    # A car creeping in a queue at 3 m/s is as quiet as a standing one, and the detector flags
    # 3 s of it. Taken as a stop outright, the speed sits at 0 with a 2 cm/s sd (150 sigmas off);
    # split into "stopped" and "creeping" (SpeedFilter.STOP_PRIOR) the sd says it may be either,
    # a turn speed then tells which, and a stop that lasts is believed.
    from strapdown.speed_filter import SpeedFilter

    dt = 0.05

    def crawl(v0=3.0, sd0=1.5, still_s=3.0):
        kf = SpeedFilter(initial_speed_sd=sd0, may_be_at_rest=False)
        kf.x[0] = v0
        for _ in range(int(round(still_s / dt))):
            kf.step(dt, 0.0, True, 0.0, 0.0)
        return kf

    kf = crawl()
    assert kf.zupt and kf._alt is not None
    assert abs(kf.speed - 3.0) / kf.speed_sd < 2.5 and kf.speed_sd > 1.0
    # a turn at 3 m/s (a_lat / yaw_rate) after the flags: both hypotheses hear it, the
    # creeping one gains weight, and within 3 s the speed is the turn's
    for _ in range(int(3.0 / dt)):
        kf.step(dt, 0.0, False, 0.9, 0.3)
    assert kf.speed == pytest.approx(3.0, abs=0.4) and kf.speed_sd < 0.6
    # a vehicle that slowed to 0.3 m/s and stands for 30 s: a stop, believed
    kf = crawl(0.3, 0.3, 30.0)
    assert kf._alt is None and kf.speed == pytest.approx(0.0, abs=0.01) and kf.speed_sd < 0.05
    # one whose dead reckoning said 2.0 +- 0.4 m/s (5 sigmas from a stop: overconfident) is
    # not taken for a crawl with certainty, and once it has stood for a minute it stands
    kf = crawl(2.0, 0.4, 1.0)
    assert 0.2 < kf._alt[0] < 0.9
    kf = crawl(2.0, 0.4, 60.0)
    assert kf._alt is None and kf.speed == pytest.approx(0.0, abs=0.01) and kf.speed_sd < 0.05
    # without the split (a stop believed outright, as before): the crawl's speed 0, its sd 2 cm/s
    monkeypatch.setattr(SpeedFilter, "STOP_PRIOR", 1.0)
    kf = crawl()
    assert kf._alt is None and kf.speed == pytest.approx(0.0, abs=1e-6) and abs(kf.speed - 3.0) / kf.speed_sd > 100


def _leaning_drive(rng, roll_per_lat=None, T=300.0, rate=50.0):
    """A slow two-wheeler's drive round corners, whose frame leans into its turns by
    ``atan(a_lat / g)`` (a balanced turn), or rolls by ``atan(roll_per_lat * a_lat)`` (a car
    body rolls out of a turn: ``roll_per_lat`` > 0, left side up in a left turn)."""
    dt = 1.0 / rate
    t = np.arange(0.0, T, dt)
    v = _stop_and_go(t, rate, 6.0, 2.0, 40.0, 10.0)
    # corners of about 4 s every 12 s, left and right in turn
    corner = np.where((t % 12) < 4, 1.0, 0.0) * np.where((t % 24) < 12, 1.0, -1.0)
    yaw_rate = 0.35 * gaussian_filter1d(corner, 0.5 * rate) * np.tanh(v / 2)
    yaw, (lat, lon, h) = _path(v, yaw_rate, dt)
    a_lat = v * yaw_rate
    roll = -np.arctan(a_lat / 9.81) if roll_per_lat is None else np.arctan(roll_per_lat * a_lat)
    roll = gaussian_filter1d(roll, 0.3 * rate)
    r_nv = Rotation.from_euler("ZYX", np.column_stack([yaw, np.zeros_like(t), roll]))
    r_vb = Rotation.from_euler("ZYX", (1.5, -0.4, 0.1))
    imu = sd.imu_from_trajectory(t, lat, lon, h, r_nv * r_vb)
    acc, gyr = _sensed(rng, imu.accel_b, imu.gyro_b, v)
    return t, acc, gyr, v


def test_a_vehicle_that_leans_into_its_turns_is_found_and_its_turn_speed_read_level(rng, monkeypatch):
    # A phone on a scooter's handlebar leans with it: in a balanced turn the lateral force
    # it measures is about zero, and a_lat / yaw_rate reads far too slow. The lean is found
    # from the gyro (roll into the turn), and the lateral force is then taken level.
    import strapdown.lean as lean

    t, acc, gyr, v = _leaning_drive(rng)
    res = sd.along_route_dead_reckoning(t, acc, gyr)
    m = res.mounting
    a_v, w_v = acc @ m.mat_vb.T, gyr @ m.mat_vb.T
    g = np.linalg.norm(m.gravity_b)
    whole = lean.LeanCompensator(50.0, g)
    one = whole.push(a_v[:, 1], w_v)
    assert whole.leaning
    chunked = lean.LeanCompensator(50.0, g)
    parts = [chunked.push(a_v[i:i + 333, 1], w_v[i:i + 333]) for i in range(0, t.size, 333)]
    np.testing.assert_allclose(np.concatenate(parts), one, rtol=0, atol=1e-12)
    err = np.sqrt(np.mean((res.speed_mps - v) ** 2))
    monkeypatch.setattr(lean, "LEAN_MARGIN", np.inf)         # never judged to lean
    err_tilted = np.sqrt(np.mean((sd.along_route_dead_reckoning(t, acc, gyr).speed_mps - v) ** 2))
    assert err < 1.0 and err < 0.85 * err_tilted      # 0.72 against 1.23 m/s with this seed
    monkeypatch.undo()
    # a car body that rolls out of its turns is not taken for a leaning one: its speeds stay
    t, acc, gyr, v = _leaning_drive(rng, roll_per_lat=0.008)
    res = sd.along_route_dead_reckoning(t, acc, gyr)
    car = lean.LeanCompensator(50.0, np.linalg.norm(res.mounting.gravity_b))
    a_lat = (acc @ res.mounting.mat_vb.T)[:, 1]
    np.testing.assert_array_equal(car.push(a_lat, gyr @ res.mounting.mat_vb.T), a_lat)
    assert not car.leaning
    assert np.sqrt(np.mean((res.speed_mps - v) ** 2)) < 0.8


def test_streaming_along_route_matches_batch_and_ignores_chunking(rng):
    t, acc, gyr, v, _, _, _ = _drive(rng, T=300.0, rate=50.0)
    batch = sd.along_route_dead_reckoning(t, acc, gyr)

    def run(sizes):
        s = sd.StreamingAlongRouteDR(50.0, batch.mounting, t0_s=t[0])
        outs, i, k = [], 0, 0
        while i < t.size:
            n = sizes[k % len(sizes)]
            outs.append(s.push(acc[i:i + n], gyr[i:i + n]))
            i, k = i + n, k + 1
        outs.append(s.flush())
        assert s.latency_s == pytest.approx(0.98, abs=0.02)   # margin 0.5 s + half a 1 s window
        return [np.concatenate([getattr(o, f) for o in outs]) for f in ("time_s", "speed_mps", "stationary")]

    a, b = run([1, 7, 300]), run([1000])
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[2], b[2])
    np.testing.assert_allclose(a[1], b[1], rtol=1e-9, atol=1e-9)   # the filter state's rounding
    ts, vs, st = a
    assert ts.size == (t.size + 1) // 2            # every decimated sample, flush included
    vb = np.interp(ts, batch.time_s, batch.speed_mps)
    vt = np.interp(ts, t, v)
    assert np.sqrt(np.mean((vs - vb) ** 2)) < 0.1
    assert np.sqrt(np.mean((vs - vt) ** 2)) < 1.1 * np.sqrt(np.mean((vb - vt) ** 2)) + 0.05
    # the stops are found, never while moving
    assert st[vt < 0.05].mean() > 0.5 and not st[vt > 1.0].any()
    with pytest.raises(ValueError, match="NaN"):
        sd.StreamingAlongRouteDR(50.0, batch.mounting).push(np.full((3, 3), np.nan), np.zeros((3, 3)))


def _rolling_drive(rng, yaw_rate, mount_yaw=2.0, rate=50.0):
    """A drive that never stops (it starts and ends rolling, 10-20 m/s), turning at
    ``yaw_rate(t)``; its samples (50 Hz) and the true forward axis in the phone's frame."""
    t = np.arange(0.0, 300.0, 1.0 / rate)
    v = 15 + 5 * np.sin(2 * np.pi * t / 60)
    _, (lat, lon, h) = _path(v, yaw_rate(t), 1.0 / rate)
    yaw = np.cumsum(yaw_rate(t)) / rate
    r_vb = Rotation.from_euler("ZYX", [mount_yaw, -0.6, 0.05])
    imu = sd.imu_from_trajectory(t, lat, lon, h, Rotation.from_euler("z", yaw[:, None]) * r_vb)
    acc = imu.accel_b + rng.normal(0, 0.05, imu.accel_b.shape) + rng.normal(0, 0.3, imu.accel_b.shape)
    gyr = imu.gyro_b + rng.normal(0, 0.003, imu.gyro_b.shape)
    return t, acc, gyr, r_vb.inv().apply([1.0, 0.0, 0.0])


@pytest.mark.parametrize("mount_yaw", [2.0, 2.0 - np.pi])
def test_mounting_sign_from_gentle_turns(rng, mount_yaw):
    # the same drive with two gentle bends (0.05 rad/s for 12 s: never the 5 s above
    # 0.08 rad/s that the turn regression needs): the sign test on them tells forward from
    # backward, whichever way round the phone sits
    def bends(t):
        return 0.05 * ((np.abs(t - 100) < 6).astype(float) - (np.abs(t - 200) < 6))
    t, acc, gyr, fwd_true = _rolling_drive(rng, bends, mount_yaw)
    m = sd.estimate_mounting_yaw(t, acc, gyr)
    assert m.method == "straights+weak turns"
    fwd_est = m.mat_vb.T @ np.array([1.0, 0.0, 0.0])
    horiz = fwd_true - np.dot(fwd_true, m.gravity_b) * m.gravity_b / np.dot(m.gravity_b, m.gravity_b)
    assert np.dot(horiz / np.linalg.norm(horiz), fwd_est) > np.cos(10 * DEG)


def test_mounting_sign_unknown_without_turns_or_stops(rng):
    # a straight drive that never stops: the forward axis shows in the accelerations, its
    # sign in nothing. The estimate must say so, and the dead reckoning must not trust it
    t, acc, gyr, _ = _rolling_drive(rng, np.zeros_like)
    m = sd.estimate_mounting_yaw(t, acc, gyr)
    assert m.method == "unknown"
    # the recording starts while driving: neither the sign nor the initial speed shows in
    # the data, and the dead reckoning says it does not know
    dr = sd.along_route_dead_reckoning(t, acc, gyr)
    assert dr.mounting.method == "unknown"
    assert np.all(dr.speed_sd_mps >= 30.0)
    # a trusted sign is not enough: no stop, turn or echo ever set the speed's level, which is
    # the integrated force from a guess of 0 m/s (SpeedFilter.LEVEL_KNOWN_BELOW_SD)
    trusted = m._replace(method="straights+starts")
    signed = sd.along_route_dead_reckoning(t, acc, gyr, mounting=trusted)
    assert np.all(signed.speed_sd_mps >= 30.0)
    # with the start's speed known, its own sigma (which then grows)
    known = sd.along_route_dead_reckoning(t, acc, gyr, mounting=trusted, initial_speed_sd=1.0)
    assert known.speed_sd_mps[0] < 30.0


def test_the_speed_is_unknown_until_a_reading_sets_its_level(rng):
    # a drive that starts rolling at 15-20 m/s and turns firmly only after 150 s: until the
    # turn, the speed is the integrated force from a guess of 0 m/s (clamped at zero), and
    # both dead reckonings say they do not know it; the turn's readings set it, and from
    # there the speed is their own, with its own sigma
    def one_turn(t):
        return 0.25 * (np.abs(t - 160) < 5)
    t, acc, gyr, _ = _rolling_drive(rng, one_turn)
    m = sd.estimate_mounting_yaw(t, acc, gyr)
    assert m.method in ("straights+turns", "turns")
    v_true = 15 + 5 * np.sin(2 * np.pi * t / 60)
    batch = sd.along_route_dead_reckoning(t, acc, gyr, mounting=m)
    stream = sd.StreamingAlongRouteDR(50.0, m, t0_s=t[0])
    out = stream.push(acc, gyr)
    rest = stream.flush()
    ts, vs, sds = (np.concatenate([out.time_s, rest.time_s]), np.concatenate([out.speed_mps, rest.speed_mps]),
                   np.concatenate([out.speed_sd_mps, rest.speed_sd_mps]))
    for tt, v, s_ in ((batch.time_s, batch.speed_mps, batch.speed_sd_mps), (ts, vs, sds)):
        before, after = tt < 150.0, tt > 170.0
        assert np.all(s_[before] >= UNKNOWN_SPEED_SD)
        assert np.all(s_[after] < UNKNOWN_SPEED_SD)
        # (the guess said 0-5 m/s where the car drove at 10-20 m/s)
        assert np.median(np.abs(v[before] - np.interp(tt[before], t, v_true))) > 5.0
        assert np.median(np.abs(v[after] - np.interp(tt[after], t, v_true))) < 3.0


def _drive_with_remount(remount, seed=7):
    from fusion.sim.drive import simulate_drive
    from fusion.sim.driver import draw_driver, draw_traffic
    from fusion.sim.geometry import city_route, geometry_of
    from fusion.sim.phone import draw_mounting, draw_phone
    from fusion.sim.road import make_road
    from fusion.sim.vehicle import draw_car

    rng = np.random.default_rng(seed)
    route, inter = city_route(rng, 3000.0)
    geom = geometry_of(route, intersections_m=inter)
    road = make_road(route.length_m, rng, intersections_m=inter)
    traffic = draw_traffic(geom, rng)
    phone, mount = draw_phone(rng, 100.0), draw_mounting(rng)
    car, driver = draw_car(rng), draw_driver(rng)
    return simulate_drive(geom, road, traffic, car, driver, phone, mount, rng, remount=remount)


def test_a_phone_that_moves_in_its_holder_is_found_and_remounted():
    # The simulator's remount: 100 s into the drive the phone turns by 20 deg in its holder
    # (over 1 s). P finds it, the dead reckoning takes a mounting for each side of it. With
    # one mounting for the whole drive, gravity leaks into the forward axis after the move:
    # that mounting's yaw sd says it is poor (30 deg, against 1 deg for each piece), and the
    # speed filter then trusts its turns less, but its speed is still twice as wrong (RMS
    # error 2.2 against 1.05 m/s; its distance ran away by 50 % before the filter read the yaw
    # sd, by 10x before SIM_VERSION 9).
    drive = _drive_with_remount((100.0, Rotation.from_euler("x", 20.0, degrees=True)))
    assert drive.meta["remount_s"] == 100.0
    rec, truth = drive.recording, drive.truth
    imu = rec.aligned(rec.accel_rate_hz)
    res = sd.along_route_dead_reckoning(imu.time_s, imu.accel_b, imu.gyro_b)
    assert res.remounts_s.size == 1 and 96.0 <= res.remounts_s[0] <= 101.0   # a 2 s block at most
    # the phone surely lay in its new attitude from the end of the first block that showed it;
    # in between, where the move happened, the speed's sd says it is not known
    assert res.settled_s.size == 1 and 100.0 < res.settled_s[0] <= res.remounts_s[0] + 12.0
    gap = (res.time_s >= res.remounts_s[0]) & (res.time_s < res.settled_s[0])
    assert gap.any() and np.all(res.speed_sd_mps[gap] >= sd.speed_filter.UNKNOWN_SPEED_SD)
    assert len(res.mountings) == 2 and all(m.method != "unknown" for m in res.mountings)
    true = np.interp(imu.time_s[-1], truth.time_s, truth.s_m) - np.interp(imu.time_s[0], truth.time_s, truth.s_m)
    whole = sd.along_route_dead_reckoning(imu.time_s, imu.accel_b, imu.gyro_b,
                                          mounting=sd.estimate_mounting_yaw(imu.time_s, imu.accel_b, imu.gyro_b))
    assert abs(res.distance_m[-1] / true - 1) < 0.3
    v = np.interp(res.time_s, truth.time_s, truth.speed_mps)
    rms, rms_whole = (np.sqrt(np.mean((r.speed_mps - v) ** 2)) for r in (res, whole))
    assert rms < 1.5 and rms_whole > 1.6 * rms
    assert whole.mounting.yaw_sd_rad > 5 * max(m.yaw_sd_rad for m in res.mountings)
    # P levels again: its vertical channel carries no gravity once the move is found
    out = sd.preprocess(rec)
    np.testing.assert_array_equal(out.remounts_s, res.remounts_s)
    late = out.time_s > res.remounts_s[0] + 20.0
    assert abs(np.median(out.signals[late, 2])) < 0.1


def test_a_remount_right_after_the_start_does_not_stop_the_dead_reckoning():
    # the phone is adjusted 8 s into the drive: the stretch before cannot tell its own yaw,
    # takes the next stretch's (marked 'unknown', so its speed sd says so) instead of failing
    drive = _drive_with_remount((8.0, Rotation.from_euler("x", 20.0, degrees=True)))
    imu = drive.recording.aligned(drive.recording.accel_rate_hz)
    res = sd.along_route_dead_reckoning(imu.time_s, imu.accel_b, imu.gyro_b)
    assert res.remounts_s.size == 1 and res.remounts_s[0] < 10.0
    assert res.mountings[0].method == "unknown" and res.mountings[1].method != "unknown"
    early = imu.time_s < res.remounts_s[0]
    assert np.all(res.speed_sd_mps[early] >= sd.speed_filter.UNKNOWN_SPEED_SD)
    assert np.all(np.isfinite(res.distance_m))


def test_a_drift_below_zero_keeps_what_it_says_of_the_bias():
    # A forward force that reads 0.25 m/s² low while the car cruises at 10 m/s with no reading
    # for 60 s: the integrated speed falls through zero. The speed reported stays at zero or
    # above, but the filter's own state goes on below it, so that the next turn speed teaches
    # the bias the whole drift (clamping the state at zero had hidden 5 m/s of it from the bias).
    from strapdown.speed_filter import SpeedFilter

    dt, v, bias = 0.05, 10.0, -0.25
    kf = SpeedFilter(initial_speed_sd=0.5)
    kf.x[0] = v
    reported = []
    for _ in range(int(60.0 / dt)):                       # cruising, no reading
        kf.step(dt, bias, False, 0.0, 0.0)
        reported.append(kf.speed)
    assert min(reported) == 0.0 and kf.x[0] < -3.0       # reported >= 0, the state below
    w = 0.2                                               # then a 5 s turn at the true speed
    for _ in range(int(5.0 / dt)):
        kf.step(dt, bias, False, v * w, w)
    assert kf.bias == pytest.approx(bias, abs=0.04)
    for _ in range(int(30.0 / dt)):                       # and 30 s on, without a reading
        kf.step(dt, bias, False, 0.0, 0.0)
    assert kf.speed == pytest.approx(v, abs=1.5)
