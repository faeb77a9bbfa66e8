import json

import numpy as np
import pymap3d
import pytest

from fusion import GnssTrack, Route, read_phyphox

from .conftest import require_gyor

LAT0, LON0 = 47.68, 17.65


def _enu_to_ll(e, n):
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, LAT0, LON0, 0.0)
    return lat, lon


def _straight(length=1000.0):
    lat, lon = _enu_to_ll(np.array([0.0, length]), np.array([0.0, 0.0]))  # due east
    return Route.from_latlon(lat, lon)


def _circle(radius=200.0, n=721):
    a = np.linspace(0.0, 2 * np.pi, n)
    lat, lon = _enu_to_ll(radius * np.sin(a), radius * (1 - np.cos(a)))  # anticlockwise (left turns) from the origin
    return Route.from_latlon(lat, lon)


def test_straight_line_length_and_projection():
    r = _straight(1000.0)
    assert r.length_m == pytest.approx(1000.0, abs=0.05)
    lat, lon = _enu_to_ll(np.array([250.0, 600.0]), np.array([10.0, -3.0]))  # north is left
    p = r.project(lat, lon)
    np.testing.assert_allclose(p.s_m, [250.0, 600.0], atol=0.05)
    np.testing.assert_allclose(p.offset_m, [10.0, -3.0], atol=0.05)


def test_circle_length_and_offset_sign():
    R = 200.0
    r = _circle(R)
    # a 720-gon is 2 n R sin(pi/n) long
    assert r.length_m == pytest.approx(2 * 720 * R * np.sin(np.pi / 720), rel=1e-4)
    # heading east then turning north: a left turn, the centre (0, R) lies to the left
    lat, lon = _enu_to_ll(np.array([R * 0.9 * np.sin(1.0)]), np.array([R - 0.9 * R * np.cos(1.0)]))
    p = r.project(lat, lon)
    assert p.s_m[0] == pytest.approx(R * 1.0, rel=1e-3)
    assert p.offset_m[0] == pytest.approx(0.1 * R, abs=0.1)


def test_at_project_round_trip():
    r = _circle()
    s = np.linspace(0, r.length_m, 57)
    lat, lon = r.at(s)
    np.testing.assert_allclose(r.project(lat, lon, continuous=True).s_m, s, atol=1e-3)
    np.testing.assert_allclose(r.project(lat, lon).offset_m, 0.0, atol=1e-3)


def test_continuous_projection_on_a_loop():
    # The loop ends where it starts: the plain nearest piece is ambiguous at the seam.
    r = _circle()
    rng = np.random.default_rng(3)
    s = np.linspace(0, r.length_m, 300)
    e, n = r.enu_at(s)
    lat, lon = _enu_to_ll(e + rng.normal(0, 4, s.size), n + rng.normal(0, 4, s.size))
    p = r.project(lat, lon, continuous=True, dt_s=1.0, max_speed_mps=30.0)
    assert np.max(np.abs(p.s_m - s)) < 15.0
    assert p.s_m[0] < 20.0 and p.s_m[-1] > r.length_m - 20.0


def test_segments_and_segment_of():
    r = _straight(1000.0)
    seg = r.segments(40)
    assert seg.edges_m.shape == (41,) and seg.midpoints_m.shape == (40,)
    assert seg.length_m == pytest.approx(r.length_m / 40)
    np.testing.assert_array_equal(r.segment_of([0.0, 24.9, 25.1, 999.9, 2000.0], 40), [0, 0, 1, 39, 39])
    with pytest.raises(ValueError, match="positive integer"):
        r.segments(0)


def test_labels_interpolate_between_fixes():
    r = _straight(1000.0)
    t = np.arange(0.0, 51.0)
    s_true = 10.0 * t
    lat, lon = _enu_to_ll(s_true, np.zeros_like(t))
    nan = np.full(t.size, np.nan)
    g = GnssTrack(t, lat, lon, np.zeros_like(t), nan, nan, np.full(t.size, 5.0), nan)
    s, seg = r.labels(g, [0.5, 10.25, 49.5], 40)
    np.testing.assert_allclose(s, [5.0, 102.5, 495.0], atol=0.05)
    np.testing.assert_array_equal(seg, [0, 4, 19])


def test_from_gnss_averages_drives():
    truth = _straight(800.0)
    rng = np.random.default_rng(7)
    drives = []
    for _ in range(6):
        t = np.arange(0.0, 81.0)
        e, n = 10.0 * t, rng.normal(0, 3.0, t.size)
        lat, lon = _enu_to_ll(e, n)
        nan = np.full(t.size, np.nan)
        drives.append(GnssTrack(t, lat, lon, np.zeros_like(t), nan, nan, np.full(t.size, 5.0), nan))
    single = Route.from_gnss(drives[0])
    merged = Route.from_gnss(drives)
    s = np.linspace(0, 800, 81)
    off1 = truth.project(*single.at(np.clip(s, 0, single.length_m))).offset_m
    off6 = truth.project(*merged.at(np.clip(s, 0, merged.length_m))).offset_m
    assert np.sqrt(np.mean(off6 ** 2)) < 0.7 * np.sqrt(np.mean(off1 ** 2))


def test_route_file_formats(tmp_path):
    lat, lon = _enu_to_ll(np.array([0.0, 100.0, 100.0]), np.array([0.0, 0.0, 100.0]))
    csv = tmp_path / "r.csv"
    csv.write_text("lat,lon\n" + "\n".join(f"{a},{b}" for a, b in zip(lat, lon)))
    gj = tmp_path / "r.geojson"
    gj.write_text(json.dumps({"type": "Feature", "geometry": {
        "type": "LineString", "coordinates": [[b, a] for a, b in zip(lat, lon)]}}))
    for p in (csv, gj):
        assert Route.from_file(p).length_m == pytest.approx(200.0, abs=0.05)
    bad = tmp_path / "bad.csv"
    bad.write_text("lat,lon\n1,2\nx,y\n")
    with pytest.raises(ValueError, match=r"bad.csv: line 3"):
        Route.from_file(bad)


def test_bad_route_input():
    with pytest.raises(ValueError, match="at least 2 points"):
        Route.from_latlon([47.0], [17.0])
    with pytest.raises(ValueError, match="finite"):
        Route.from_latlon([47.0, np.nan], [17.0, 17.1])


def test_route_from_real_gyor_track():
    root = require_gyor()
    rec = read_phyphox(root / "rsq_q2-01")  # this drive ends near where it starts
    route = Route.from_gnss(rec)
    g = rec.gnss
    ok = g.valid() & (g.h_accuracy_m <= 30)
    p = route.project(g.lat_deg[ok], g.lon_deg[ok], continuous=True)
    assert np.median(np.abs(p.offset_m)) < 1.0
    assert p.s_m[0] < 50 and p.s_m[-1] > route.length_m - 50
    s = route.distance_along(rec, rec.accel_time_s)
    assert np.all(np.diff(s) >= 0)
    # distance along the route against the integral of the phone's GNSS speed
    sp = np.where(np.isfinite(g.speed_mps), g.speed_mps, 0.0)
    travelled = np.sum(0.5 * (sp[1:] + sp[:-1]) * np.diff(g.time_s))
    assert route.length_m == pytest.approx(travelled, rel=0.1)


def test_travel_direction_and_reversed_route():
    import pymap3d

    from fusion import GnssTrack

    lat0, lon0 = 47.68, 17.65
    e = np.linspace(0.0, 800.0, 9)
    n = 50.0 * np.sin(e / 200.0)
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, lat0, lon0, 0.0)
    route = Route.from_latlon(lat, lon, name="wavy")
    tf = np.arange(0.0, 90.0, 1.0)
    ef = np.clip(10.0 * (tf - 5), 0, 800)          # stands 5 s, then 10 m/s east
    la, lo, _ = pymap3d.enu2geodetic(ef, 50.0 * np.sin(ef / 200.0) + 3.0, 0.0, lat0, lon0, 0.0)
    k = tf.size

    def track(la_, lo_, name):
        return GnssTrack(tf, la_, lo_, np.zeros(k), np.full(k, 10.0), np.zeros(k), np.full(k, 5.0),
                         np.full(k, 5.0), source=name)

    fwd, back = track(la, lo, "fwd.zip"), track(la[::-1], lo[::-1], "back.zip")
    assert route.travel_direction(fwd) > 0.95 and route.travel_direction(back) < -0.95
    rev = route.reversed()
    assert rev.length_m == pytest.approx(route.length_m)
    assert rev.travel_direction(back) > 0.95
    s = rev.distance_along(back, tf)
    assert s[-1] == pytest.approx(route.length_m, abs=15.0) and np.all(np.diff(s) >= 0)
    with pytest.raises(ValueError, match=r"back.zip runs backwards along the route 'wavy'.*reversed\(\)"):
        route.distance_along(back, tf)
