"""Road-profile matching (fusion.vibration_map) on a road whose signature is known."""
import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from fusion.vibration_map import (BAND_MARGIN_M, BLOCK_S, ProfileMatcher, VibrationMap, learn_vibration_map,
                                  window_envelopes)

LENGTH = 2000.0


def _road(rng, cell=0.5):
    """A log-envelope signature along the road: smooth random bumps of about 5-10 m."""
    x = np.arange(0.0, LENGTH, cell)
    return x, gaussian_filter1d(rng.normal(size=x.size), 6.0 / cell) * 10.0


def _drive(rng, x, sig, offset_m, noise=0.4):
    """Window labels (s, t) and envelope blocks (8 per 2 s window) of one drive whose GNSS
    labels are ``offset_m`` off the truth."""
    t_w = np.arange(1.0, 300.0, 2.0)
    v = 8.0 + 3.0 * np.sin(2 * np.pi * t_w / 90.0) + rng.normal(0, 0.3)
    s_w = np.cumsum(v * 2.0)
    keep = s_w < LENGTH - 20
    t_w, s_w = t_w[keep], s_w[keep]
    tb = (t_w - 1.0)[:, None] + (np.arange(8) + 0.5) * BLOCK_S
    s_b = np.interp(tb, t_w, s_w)
    env = np.interp(s_b, x, sig) + rng.normal(0, noise, s_b.shape) + rng.normal(0, 1.0)  # a car's own gain
    return env, tb, s_w + offset_m, t_w, s_b


def test_window_envelopes_follow_the_vertical_vibration():
    w = np.zeros((3, 40, 6))
    w[1, :, 2] = np.tile([1.0, -1.0], 20)        # RMS 1 on z
    w[2, :, 0] = 5.0                              # only x: no vertical vibration
    e = window_envelopes(w)
    assert e.shape == (3, 8)
    np.testing.assert_allclose(e[1], np.log(1.0 + 1e-3), atol=0.05)
    assert np.all(e[2] < -6) and np.all(e[0] < -6)
    with pytest.raises(ValueError, match="shape"):
        window_envelopes(np.zeros((3, 40)))


def test_map_registers_the_drives_and_recovers_the_signature(rng):
    x, sig = _road(rng)
    offsets = [0.0, 6.0, -6.0, 3.0, -3.0, 0.0]
    parts = [_drive(rng, x, sig, o) for o in offsets]
    env = np.concatenate([p[0] for p in parts])
    tb = np.concatenate([p[1] for p in parts])
    s_w = np.concatenate([p[2] for p in parts])
    t_w = np.concatenate([p[3] for p in parts])
    lengths = [p[2].size for p in parts]
    vmap = learn_vibration_map(env, tb, s_w, t_w, lengths, LENGTH)
    assert vmap is not None and vmap.n_cells == 1000
    # each drive shifted back by its GNSS offset (relative to their median), within one cell
    rel = np.array(offsets) - np.median(offsets)
    np.testing.assert_allclose(vmap.shifts_m, -rel, atol=2.0)
    centres = (np.arange(vmap.n_cells) + 0.5) * vmap.cell_m
    ok = np.isfinite(vmap.values)
    assert ok.mean() > 0.95
    assert np.corrcoef(vmap.values[ok], np.interp(centres[ok], x, sig))[0, 1] > 0.9
    back = VibrationMap.from_dict(vmap.to_dict(), LENGTH)
    np.testing.assert_array_equal(back.values, vmap.values)
    # the correlations where a drive was driven and elsewhere, leave-one-drive-out: the
    # drives share one signature (plus noise), so the two lie far apart
    assert vmap.n_calibration >= 20
    assert vmap.r_on[0] > 0.6 and vmap.r_on[0] > vmap.r_off[0] + 0.4
    assert back.r_on == pytest.approx(vmap.r_on) and back.r_off == pytest.approx(vmap.r_off)
    r = np.linspace(-1, 1, 401)
    llr = vmap.log_ratio(r)
    assert np.all(np.diff(llr) >= -1e-12) and llr[0] < 0 < llr[-1]
    with pytest.raises(ValueError, match="damaged"):
        VibrationMap.from_dict({**vmap.to_dict(), "r_off": [0.1, -0.2]}, LENGTH)
    with pytest.raises(ValueError, match="does not fit"):
        VibrationMap.from_dict(vmap.to_dict(), 3 * LENGTH)


def test_one_drive_learns_the_null_from_its_own_road(rng):
    # with one drive no other can be matched where it was driven (r_on stays the default),
    # but its stretches against its own map far from where they were taken are the road's
    # null: on this smooth road (bumps of 5-10 m) wider than the default's
    from fusion.vibration_map import DEFAULT_R_OFF, DEFAULT_R_ON

    x, sig = _road(rng)
    env, tb, s_w, t_w, _ = _drive(rng, x, sig, 0.0)
    vmap = learn_vibration_map(env, tb, s_w, t_w, [s_w.size], LENGTH)
    assert vmap.n_calibration == 0 and vmap.r_on == DEFAULT_R_ON
    assert vmap.r_off != DEFAULT_R_OFF and 0.0 < vmap.r_off[1] < 1.0
    assert vmap.r_off[1] > 0.12                # wider than the old default's 0.1 +- 0.12
    # the same null as a second drive's stretches against this one's map (leave-one-out with
    # two drives), within its spread
    two = [_drive(rng, x, sig, 0.0) for _ in range(2)]
    vm2 = learn_vibration_map(*(np.concatenate([p[i] for p in two]) for i in range(4)), [p[2].size for p in two],
                              LENGTH)
    assert vm2.n_calibration >= 20
    assert abs(vmap.r_off[0] - vm2.r_off[0]) < 0.5 * vm2.r_off[1]
    assert 0.5 < vmap.r_off[1] / vm2.r_off[1] < 2.0
    # 900 m of one drive hold a few stretches of 200 m far enough apart (each gives up to 25
    # samples of the null, but there are fewer than 20 of them): too few to learn even the null
    short = s_w < 900.0
    nb = int(short.sum())
    vs = learn_vibration_map(env[:nb], tb[:nb], s_w[:nb], t_w[:nb], [nb], LENGTH)
    assert vs.r_off == DEFAULT_R_OFF and vs.r_on == DEFAULT_R_ON


def _matcher_after(vmap, x, sig, rng, s_end, scale=1.0, v=10.0):
    """A matcher fed 300 m of 2 s windows driven at ``v``, the last one ending at ``s_end``
    (the distance the matcher sees is ``scale`` times the truth, as a dead reckoning with
    a scale error gives it)."""
    m = ProfileMatcher(vmap, stretch_m=200.0)
    dt = 2.0
    s = s_end - 300.0
    while s < s_end - 1e-9:
        s_b = s + v * dt * (np.arange(8) + 0.5) / 8
        m.push(np.interp(s_b, x, sig) + rng.normal(0, 0.4, 8), v * scale, dt)
        s += v * dt
    m.last_centre_m = s - v * dt / 2           # the truth at the last window's centre
    return m


@pytest.mark.parametrize("scale,v", [(1.0, 10.0), (1.05, 10.0), (1.0, 25.0), (1.0, 32.0)])
def test_matcher_finds_the_position_anywhere_on_the_route(rng, scale, v):
    # at any speed (the blocks of a 2 s window lie v/4 m apart: 8 m at 32 m/s), and at the
    # centre of the last window, where the filter's state is (not at its end, v x 1 s ahead)
    x, sig = _road(rng)
    centres = np.arange(0.0, LENGTH, 2.0) + 1.0
    vmap = VibrationMap(2.0, (np.interp(centres, x, sig) - sig.mean()) / sig.std(), np.ones(1000, int), [])
    edges = np.arange(0.0, LENGTH + 1e-9, 2.0)           # fine filter cells, to see the offset
    for s_end in (450.0, 1210.0, 1830.0):
        m = _matcher_after(vmap, x, sig, rng, s_end, scale, v)
        lik = m.likelihood(edges, np.ones(edges.size - 1), gain=10.0, dd=v * 2.0)
        assert lik is not None and lik.shape == (edges.size - 1,)
        best = 0.5 * (edges[np.argmax(lik)] + edges[np.argmax(lik) + 1])
        centre = m.last_centre_m
        assert abs(best - centre) <= 4.0 + 0.06 * 200.0 * (scale != 1.0), (s_end, best, centre)
        # where it was driven the stretch is evidence for being on the route, elsewhere against
        assert lik.max() > 1.0 and np.median(lik) < 1.0
        # the band: farther than BAND_MARGIN_M from where the prior has mass, nothing is
        # matched: the ratio against off the route is 1 at gain 1; a larger gain sharpens
        # the shape and keeps the mean under the prior, so there it is one constant
        prior = np.zeros(edges.size - 1)
        prior[(edges[:-1] > s_end - 300) & (edges[:-1] < s_end + 300)] = 1.0
        outside = np.abs(edges[:-1] + 1.0 - s_end) > 300 + BAND_MARGIN_M + 4.0
        assert outside.sum() > 100
        lik_1 = m.likelihood(edges, prior, gain=1.0, dd=v * 2.0)
        np.testing.assert_allclose(lik_1[outside], 1.0, rtol=1e-12)
        assert np.any(np.abs(lik_1[~outside] - 1.0) > 1e-3)
        lik_b = m.likelihood(edges, prior, gain=10.0, dd=v * 2.0)
        assert np.ptp(lik_b[outside]) <= 1e-12 * lik_b[outside].max()
        assert prior @ lik_b == pytest.approx(prior @ lik_1, rel=1e-9)


def test_stretch_too_short_or_with_a_hole_gives_nothing(rng):
    x, sig = _road(rng)
    vmap = VibrationMap(2.0, rng.normal(size=1000), np.ones(1000, int), [])
    m = ProfileMatcher(vmap, stretch_m=200.0)
    edges = np.arange(0.0, LENGTH + 1e-9, 10.0)
    for _ in range(5):                                    # 100 m: shorter than the stretch
        m.push(rng.normal(size=8), 10.0, 2.0)
    assert m.likelihood(edges, np.ones(edges.size - 1), 10.0, 20.0) is None
    m.push(np.zeros(0), 10.0, 6.0)                        # 60 m without an envelope: a hole
    for _ in range(8):
        m.push(rng.normal(size=8), 10.0, 2.0)
    assert m.likelihood(edges, np.ones(edges.size - 1), 10.0, 20.0) is None


def test_a_flat_road_gives_no_evidence(rng):
    # a smooth new road: the map is noise, the stretch is noise, and the likelihood hardly
    # varies (the filter then rests on the segmentor and the dead reckoning)
    vmap = VibrationMap(2.0, rng.normal(size=1000), np.ones(1000, int), [])
    x = np.arange(0.0, LENGTH, 0.5)
    m = _matcher_after(vmap, x, np.zeros_like(x), rng, 1000.0)
    edges = np.arange(0.0, LENGTH + 1e-9, 10.0)
    lik = m.likelihood(edges, np.ones(edges.size - 1), gain=1.0, dd=20.0)
    # each cell's ratio against "off the route": a stretch of noise matches nowhere, so the
    # evidence leans towards "not on this road" in most cells and favours none by much
    w = 20.0 / 200.0
    assert lik is not None and np.median(np.log(lik)) < 0
    assert lik.max() / lik.min() < np.exp(w * 8.0)
    # off: no likelihood at all
    assert m.likelihood(edges, np.ones(edges.size - 1), gain=0.0, dd=20.0) is None


@pytest.mark.parametrize("cell_m", [10.0, 10.3, 7.7])
def test_filter_cells_that_do_not_line_up_with_the_map(rng, cell_m):
    # filter cells whose edges fall between the map's 2 m cells, and the route's first
    # stretch (before a full stretch can end there): the best cell is the truth's, never a
    # cell at the edge of the matched band
    x, sig = _road(rng)
    centres = np.arange(0.0, LENGTH, 2.0) + 1.0
    vmap = VibrationMap(2.0, (np.interp(centres, x, sig) - sig.mean()) / sig.std(), np.ones(1000, int), [])
    edges = np.arange(0.0, LENGTH + 1e-9, cell_m)
    for s_end, lo, hi in ((310.0, 0.0, 700.0), (1210.0, 900.0, 1500.0), (1610.0, 1300.0, 2000.0)):
        m = _matcher_after(vmap, x, sig, rng, s_end)
        prior = ((edges[:-1] >= lo) & (edges[:-1] < hi)).astype(float)
        for gain in (1.0, 3.0, 10.0):
            lik = m.likelihood(edges, prior, gain=gain, dd=20.0)
            best = 0.5 * (edges[np.argmax(lik)] + edges[np.argmax(lik) + 1])
            assert abs(best - m.last_centre_m) <= cell_m + 4.0, (cell_m, s_end, gain, best)


def test_a_hole_in_the_map_is_no_evidence(rng):
    # 30 m that no training drive covered: the stretches that cross it are matched against
    # nothing, so those cells keep a ratio of 1, neither for nor against being there
    x, sig = _road(rng)
    centres = np.arange(0.0, LENGTH, 2.0) + 1.0
    vals = (np.interp(centres, x, sig) - sig.mean()) / sig.std()
    vals[560:575] = np.nan                               # 1120-1150 m
    vmap = VibrationMap(2.0, vals, np.ones(1000, int), [])
    m = _matcher_after(vmap, x, sig, rng, 1210.0)
    edges = np.arange(0.0, LENGTH + 1e-9, 2.0)
    prior = ((edges[:-1] >= 1100) & (edges[:-1] < 1300)).astype(float)
    lik = m.likelihood(edges, prior, gain=1.0, dd=20.0)
    r = m.correlation(0, vmap.n_cells - 1)
    blind = np.zeros(vmap.n_cells, bool)
    blind[m.n_q - 1:m.n_q - 1 + r.size] = np.isnan(r)
    assert blind[600] and blind[660]                     # ends at 1200 and 1320 m: they see the hole
    np.testing.assert_allclose(lik[blind], 1.0, rtol=1e-12)
    assert lik[~blind & (prior > 0)].max() > 1.0


def test_the_envelope_realism_benchmark_pairs_drives_of_several_vehicles():
    # the first drives of a campaign are mostly one vehicle's: the benchmark takes two of each
    from types import SimpleNamespace

    from fusion.benchmark.envelope_realism import pick_drives

    drives = [SimpleNamespace(drive_id=f"d{i}", vehicle=f"car{i // 5}") for i in range(20)]
    got = pick_drives(drives, 6)
    assert [d.drive_id for d in got] == ["d0", "d1", "d5", "d6", "d10", "d11"]
    assert len(pick_drives(drives[:3], 10)) == 2        # one vehicle: two of its drives, no more


def _speed_drive(rng, x, sig, k, v_of_t):
    """Window labels (s, t), envelope blocks and block speeds of a drive whose log envelope
    is the road's plus ``k`` log(speed) (vibration grows with speed) plus a car's own gain."""
    t_w = np.arange(1.0, 400.0, 2.0)
    v = v_of_t(t_w)
    s_w = np.cumsum(v * 2.0)
    keep = s_w < LENGTH - 20
    t_w, s_w, v = t_w[keep], s_w[keep], v[keep]
    tb = (t_w - 1.0)[:, None] + (np.arange(8) + 0.5) * BLOCK_S
    s_b, v_b = np.interp(tb, t_w, s_w), np.interp(tb, t_w, v)
    env = np.interp(s_b, x, sig) + k * np.log(v_b) + rng.normal(0, 0.3, s_b.shape) + rng.normal(0, 1.0)
    return env, tb, s_w, t_w


def test_the_map_learns_how_vibration_grows_with_speed_and_removes_it(rng):
    # drives at 4-16 m/s whose log envelope grows as 0.8 log(speed): the map learns the
    # exponent (each drive about its own means), keeps it (saved and read back), and both
    # the map and every query have it removed, so a stretch driven through a slow-down
    # correlates with the map where it was driven better than without the correction
    from fusion.vibration_map import speed_exponent

    x, sig = _road(rng)
    sig = 0.3 * sig                                    # a road whose signature is as large as the speed's
    parts = [_speed_drive(rng, x, sig, 0.8, lambda t, p=p: 10.0 + 6.0 * np.sin(2 * np.pi * t / 70.0 + p))
             for p in (0.0, 1.0, 2.0, 3.0, 4.0)]
    env, tb, s_w, t_w = (np.concatenate([p[i] for p in parts]) for i in range(4))
    vmap = learn_vibration_map(env, tb, s_w, t_w, [p[2].size for p in parts], LENGTH)
    assert vmap.speed_exponent == pytest.approx(0.8, abs=0.1)
    centres = (np.arange(vmap.n_cells) + 0.5) * vmap.cell_m
    ok = np.isfinite(vmap.values)
    assert np.corrcoef(vmap.values[ok], np.interp(centres[ok], x, sig))[0, 1] > 0.9
    back = VibrationMap.from_dict(vmap.to_dict(), LENGTH)
    assert back.speed_exponent == vmap.speed_exponent
    assert VibrationMap.from_dict({k: v for k, v in vmap.to_dict().items() if k != "speed_exponent"},
                                  LENGTH).speed_exponent == 0.0       # a map saved before: none
    with pytest.raises(ValueError, match="speed_exponent"):
        VibrationMap.from_dict({**vmap.to_dict(), "speed_exponent": -1.0}, LENGTH)
    # a road whose envelope does not follow the speed learns little: one drive's road and
    # speed are confounded (measured 0.13 on this one), and a slope below 0 is clipped
    flat = [_speed_drive(rng, x, sig, 0.0, lambda t: 10.0 + 6.0 * np.sin(2 * np.pi * t / 70.0))]
    e0, tb0, s0, t0 = flat[0]
    assert learn_vibration_map(e0, tb0, s0, t0, [s0.size], LENGTH).speed_exponent < 0.25
    drives = [(e.ravel(), None, np.interp(b.ravel(), t, np.gradient(s, t))) for e, b, s, t in parts]
    assert speed_exponent(drives) == pytest.approx(vmap.speed_exponent, abs=1e-9)
    assert speed_exponent([]) == 0.0
    # a query through a slow-down (16 -> 3 -> 16 m/s) ending at 1500 m
    no_k = VibrationMap(vmap.cell_m, vmap.values, vmap.n_drives, vmap.shifts_m, vmap.r_on, vmap.r_off,
                        vmap.n_calibration, 0.0)
    r_true = {}
    for name, mp in (("with", vmap), ("without", no_k)):
        m = ProfileMatcher(mp, stretch_m=200.0)
        s, dt = 1200.0, 2.0
        k_w = 0
        while s < 1500.0 - 1e-9:
            v = 3.0 + 13.0 * abs(np.cos(np.pi * (s - 1200.0) / 300.0))
            s_b = s + v * dt * (np.arange(8) + 0.5) / 8
            m.push(np.interp(s_b, x, sig) + 0.8 * np.log(v) + rng.normal(0, 0.1, 8), v, dt)
            s += v * dt
            k_w += 1
        end = int((s - v * dt / 2) / mp.cell_m)
        r = m.correlation(end - 3, end + 3)
        r_true[name] = float(np.nanmax(r))
    assert r_true["with"] > r_true["without"] + 0.05, r_true
