"""The GNSS smoother, routes from GNSS, and the simulated GNSS's time structure."""
import numpy as np
import pymap3d
import pytest

from fusion import GnssTrack, Route
from fusion.benchmark.gnss_labels import gnss_second_difference, label_errors, speed_steps
from fusion.gnss import ACCURACY_TO_SD, GnssSmootherConfig, smooth_gnss
from fusion.sim import make_campaign
from fusion.sim.phone import simulate_gnss

LAT0, LON0 = 47.68, 17.65


def _track(t, e, n, *, speed=None, course_deg=None, acc=5.0):
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, LAT0, LON0, 0.0)
    nan = np.full(t.size, np.nan)
    return GnssTrack(t, lat, lon, np.zeros_like(t), nan if speed is None else speed,
                     nan if course_deg is None else course_deg, np.full(t.size, acc), nan)


def test_accuracy_radius_to_sigma():
    # a 68 % circle of a circular Gaussian: P(r <= k sigma) = 1 - exp(-k²/2) = 0.68
    k = 1.0 / ACCURACY_TO_SD
    assert 1 - np.exp(-k * k / 2) == pytest.approx(0.68, abs=1e-3)


def test_smoother_closed_form_constant_velocity():
    # noise-free fixes of a constant velocity: the smoother returns them and the velocity
    t = np.arange(0.0, 60.0)
    tr = _track(t, 12.0 * t, -5.0 * t)
    sm = smooth_gnss(tr, origin_deg=(LAT0, LON0, 0.0))
    np.testing.assert_allclose(sm.east_m, 12.0 * t, atol=0.05)
    np.testing.assert_allclose(sm.north_m, -5.0 * t, atol=0.05)
    np.testing.assert_allclose(sm.vel_e_mps[5:-5], 12.0, atol=0.02)
    np.testing.assert_allclose(sm.vel_n_mps[5:-5], -5.0, atol=0.02)
    # Hermite between states reproduces a straight line exactly
    e, n = sm.at([10.5, 33.25])
    np.testing.assert_allclose(e, [126.0, 399.0], atol=0.05)


def test_smoother_reduces_noise_and_rejects_an_outlier():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 200.0)
    e_true, n_true = 10.0 * t, 30.0 * np.sin(t / 30.0)
    e, n = e_true + rng.normal(0, 3.0, t.size), n_true + rng.normal(0, 3.0, t.size)
    e[100] += 80.0  # one reflected fix
    acc = 3.0 / ACCURACY_TO_SD
    sm = smooth_gnss(_track(t, e, n, acc=acc), origin_deg=(LAT0, LON0, 0.0))
    assert 100 in sm.rejected
    err = np.hypot(sm.east_m - e_true, sm.north_m - n_true)
    raw = np.hypot(e - e_true, n - n_true)
    assert np.sqrt(np.mean(err ** 2)) < 0.6 * np.sqrt(np.mean(np.delete(raw, 100) ** 2))
    assert err[100] < 5.0
    # statistical consistency of the smoothed sd on the interior (one seed, 200 fixes)
    z = ((sm.east_m - e_true) / sm.pos_sd_m)[10:-10]
    assert 0.6 < np.sqrt(np.mean(z ** 2)) < 1.6


def test_smoother_uses_doppler_velocity():
    # with the phone's speed and course, a noisy curve is followed more closely
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 300.0)
    ang = t / 40.0                                 # a 400 m-radius circle at 10 m/s
    e_true, n_true = 400.0 * np.sin(ang), 400.0 * (1 - np.cos(ang))
    course = np.degrees(np.arctan2(np.cos(ang), np.sin(ang)))  # clockwise from north
    e, n = e_true + rng.normal(0, 4.0, t.size), n_true + rng.normal(0, 4.0, t.size)
    spd = 10.0 + rng.normal(0, 0.3, t.size)
    crs = np.mod(course + rng.normal(0, 2.0, t.size), 360.0)
    plain = smooth_gnss(_track(t, e, n, acc=6.0), origin_deg=(LAT0, LON0, 0.0))
    dopp = smooth_gnss(_track(t, e, n, speed=spd, course_deg=crs, acc=6.0), origin_deg=(LAT0, LON0, 0.0))
    rms = [np.sqrt(np.mean((s.east_m - e_true) ** 2 + (s.north_m - n_true) ** 2)) for s in (plain, dopp)]
    assert rms[1] < 0.8 * rms[0]


def test_smoother_refuses_too_few_fixes_and_bad_config():
    t = np.arange(3.0)
    tr = _track(t, t, t)
    nan_tr = GnssTrack(t, np.full(3, np.nan), np.full(3, np.nan), np.zeros(3), np.zeros(3), np.zeros(3),
                       np.full(3, 5.0), np.zeros(3), source="x/Location.csv")
    with pytest.raises(ValueError, match=r"0 usable fixes in x/Location.csv"):
        smooth_gnss(nan_tr)
    with pytest.raises(ValueError, match="accel_sd_mps2 must be a positive"):
        GnssSmootherConfig(accel_sd_mps2=0.0)
    assert smooth_gnss(tr).time_s.size == 3


def _l_route(s):
    """The L of the route tests: east for 1000 m, then north. (east, north) at along-track
    distances ``s`` and the true route."""
    e = np.where(s < 1000, s, 1000.0)
    n = np.where(s < 1000, 0.0, s - 1000.0)
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, LAT0, LON0, 0.0)
    return e, n, Route.from_latlon(lat, lon)


def _farthest(route, other, step_m=2.0):
    """The largest distance of ``route``'s points (every ``step_m``) from ``other``, m."""
    lat, lon = route.at(np.arange(0.0, route.length_m, step_m))
    p = other.project(lat, lon, continuous=True)
    e_o, n_o = other.enu_at(p.s_m)
    e, n = other.to_enu(lat, lon)
    return float(np.hypot(e - e_o, n - n_o).max())


def test_route_bridges_a_gnss_gap_with_the_smoothers_motion_not_a_chord():
    """One drive, no fix for 14 s around the corner of an L (a tunnel, a street canyon): the
    route follows the smoother's motion (cubic Hermite with the speeds at both ends) across
    the gap. A straight chord cut the corner by 61 m and made the route 50 m short."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 167.0)
    s = 12.0 * t
    e, n, true = _l_route(s)
    keep = np.abs(s - 1000.0) > 84.0
    course = np.where(s < 1000, 90.0, 0.0) + rng.normal(0, 2.0, t.size)
    tr = _track(t, e + rng.normal(0, 2, t.size), n + rng.normal(0, 2, t.size), acc=4.0,
                speed=12.0 + rng.normal(0, 0.3, t.size), course_deg=np.mod(course, 360.0))
    tr = GnssTrack(*(getattr(tr, f)[keep] for f in ("time_s", "lat_deg", "lon_deg", "height_m", "speed_mps",
                                                    "heading_deg", "h_accuracy_m", "v_accuracy_m")))
    route = Route.from_gnss(tr)
    assert _farthest(true, route) < 40.0           # 31 m (the chord: 61 m)
    assert route.length_m == pytest.approx(true.length_m, abs=42.0)   # 33 m short (the chord: 50 m)


def test_route_across_a_gap_in_which_the_vehicle_stood_stays_on_the_road():
    """170 s without fixes round the corner of an L, 150 s of it standing at the corner: the
    speeds at the gap's ends (12 m/s) say nothing of the distance covered, and the Hermite
    tangents are capped at 1.5 chords (fusion.gnss.HERMITE_TANGENT_CAP); uncapped, the route
    bulged 274 m off the road. A straight track keeps its ends."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 317.0)
    t_corner = 1000.0 / 12.0
    s = np.where(t < t_corner, 12.0 * t, np.where(t < t_corner + 150.0, 1000.0, 12.0 * (t - 150.0)))
    v = np.where((t >= t_corner) & (t < t_corner + 150.0), 0.0, 12.0)
    e, n, true = _l_route(s)
    keep = np.abs(t - (t_corner + 75.0)) > 85.0
    course = np.where(s < 1000, 90.0, 0.0) + rng.normal(0, 2.0, t.size)
    tr = _track(t[keep], (e + rng.normal(0, 2, t.size))[keep], (n + rng.normal(0, 2, t.size))[keep], acc=4.0,
                speed=(v + rng.normal(0, 0.3, t.size))[keep], course_deg=np.mod(course, 360.0)[keep])
    route = Route.from_gnss(tr)
    assert _farthest(route, true) < 40.0          # 29 m
    assert route.length_m == pytest.approx(true.length_m, rel=0.03)   # 44 m short
    # a straight drive: the route runs to its last fix
    t = np.arange(0.0, 101.0)
    straight = Route.from_gnss(_track(t, 20.0 * t, np.zeros_like(t), acc=1.0, speed=np.full(t.size, 20.0),
                                      course_deg=np.full(t.size, 90.0)))
    assert straight.length_m == pytest.approx(2000.0, abs=1.0)


def test_route_length_is_not_inflated_by_gnss_noise():
    # a 2 km L-shaped route driven at 12 m/s with white 4 m noise on every fix: a polyline
    # through the raw fixes is over 5 % too long; the smoothed route is within 1 %, and
    # within 0.3 % with the phone's Doppler speed and course
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 167.0)
    s = 12.0 * t
    e, n, true = _l_route(s)
    true_len = true.length_m
    tr = _track(t, e + rng.normal(0, 4, t.size), n + rng.normal(0, 4, t.size), acc=6.0)
    raw_len = np.sum(np.hypot(*np.diff(np.vstack(pymap3d.geodetic2enu(tr.lat_deg, tr.lon_deg, 0, LAT0, LON0, 0)[:2]), axis=1)))
    assert raw_len > 1.05 * true_len
    assert Route.from_gnss(tr).length_m == pytest.approx(true_len, rel=0.01)
    course = np.where(s < 1000, 90.0, 0.0) + rng.normal(0, 2.0, t.size)
    tr_d = GnssTrack(tr.time_s, tr.lat_deg, tr.lon_deg, tr.height_m, 12.0 + rng.normal(0, 0.3, t.size),
                     np.mod(course, 360.0), tr.h_accuracy_m, tr.v_accuracy_m)
    assert Route.from_gnss(tr_d).length_m == pytest.approx(true_len, rel=0.003)


def test_simulated_gnss_error_is_smooth_like_a_phone():
    # the error's second difference at 1 Hz, on a straight at constant speed (no vehicle
    # acceleration), is below the real iPhone exports' 0.35-1.5 m/s² (median per file)
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 1800.0, 0.1)
    g = simulate_gnss(t, 10.0 * t, np.zeros_like(t), np.full(t.size, 10.0), np.full(t.size, np.pi / 2), rng)
    lat, lon, _ = pymap3d.enu2geodetic(g["east_m"], g["north_m"], 0.0, LAT0, LON0, 0.0)
    nan = np.full(lat.size, np.nan)
    d2 = gnss_second_difference(GnssTrack(g["time_s"], lat, lon, nan, nan, nan, nan, nan))
    assert 0.3 < d2 < 1.5
    err = g["north_m"]
    assert 1.5 < np.std(err) < 6.0    # a few metres, as phones (2DRMS 3-5 m open sky)


@pytest.mark.slow
def test_routes_and_labels_from_simulated_gnss(tmp_path):
    # the simulated car-quick campaign: the route from one drive's GNSS and the labels of
    # every training drive on it, against the truth (the goals of the evidence issue are
    # set on the paper-scale car, see docs/RESULTS.md; a 1.5 km route is stricter in %)
    camp = make_campaign("car-quick", tmp_path, n_jobs=1, progress=False)
    train = camp.split("train")
    recs = [camp.recording(d) for d in train]
    route = Route.from_gnss(recs[0])
    assert route.length_m == pytest.approx(camp.route.length_m, rel=0.01)
    errs = np.concatenate([label_errors(route, r, camp.truth(d)) for r, d in zip(recs[:4], train[:4])])
    assert np.median(errs) < 3.0
    assert np.percentile(errs, 95) < 15.0


def test_distance_along_across_a_gnss_gap():
    # a straight 6 km road at 20 m/s with a 60 s gap in the fixes: the distance after the gap
    # follows the fixes (the projection's reach scales with the time, not the median step)
    lat, lon, _ = pymap3d.enu2geodetic(np.array([0.0, 6000.0]), np.zeros(2), 0.0, LAT0, LON0, 0.0)
    route = Route.from_latlon(lat, lon)
    t = np.concatenate([np.arange(0.0, 60.0), np.arange(120.0, 250.0)])
    tr = _track(t, 20.0 * t, np.zeros_like(t), speed=np.full(t.size, 20.0), course_deg=np.full(t.size, 90.0))
    q = np.array([30.0, 121.0, 130.0, 200.0])
    np.testing.assert_allclose(route.distance_along(tr, q), 20.0 * q, atol=3.0)
    # the smoother's state spacing is irregular across the gap; its velocity stays right
    sm = smooth_gnss(tr, origin_deg=(LAT0, LON0, 0.0))
    np.testing.assert_allclose(sm.vel_e_mps, 20.0, atol=0.05)


def test_time_to_nearest_fix():
    from fusion.gnss import time_to_nearest_fix

    d = time_to_nearest_fix([10.0, 11.0, 30.0], [0.0, 10.4, 20.0, 29.0, 45.0])
    np.testing.assert_allclose(d, [10.0, 0.4, 9.0, 1.0, 15.0])
    assert np.all(np.isinf(time_to_nearest_fix([], [1.0, 2.0])))
    np.testing.assert_allclose(time_to_nearest_fix([5.0], [0.0, 5.0, 7.5]), [5.0, 0.0, 2.5])


def test_speed_steps_are_the_gnss_speeds_change_while_moving():
    # 1 Hz fixes: 20 s standing, 10 s at +1.5 m/s², 20 s cruising, a 10 s hole in the fixes
    # while the car speeds up by 1 m/s² (interpolated across it: steps of 1 m/s², which must
    # not count), then 5 s braking at -3 m/s² from 25 m/s: the moving steps only
    t = np.arange(0.0, 70.0)
    v = np.interp(t, [0, 20, 30, 50, 60, 64, 69], [0, 0, 15, 15, 25, 25, 10])
    keep = (t <= 50) | (t >= 60)
    tr = _track(t[keep], np.cumsum(v)[keep], np.zeros(keep.sum()), speed=v[keep])
    a = speed_steps(tr)
    assert a.size > 0 and np.all(np.abs(a) <= 3.0 + 1e-9)
    assert np.sum(np.isclose(a, 1.5)) >= 4 and np.sum(np.isclose(a, -3.0)) >= 1
    assert not np.any(np.isclose(a, 1.0, atol=0.05))        # no step spans the hole
    steps_all = speed_steps(_track(t, np.cumsum(v), np.zeros(t.size), speed=v))
    assert np.sum(np.isclose(steps_all, 1.0, atol=0.05)) >= 4  # (with the fixes there, they count)
    assert speed_steps(_track(t[:1], t[:1], t[:1], speed=v[:1])).size == 0
