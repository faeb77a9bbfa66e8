import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

import strapdown as sd
from fusion import Recording
from strapdown import PreprocessConfig, StreamingPreprocessor, preprocess, preprocess_uniform


def _tilted_drive(rng, rate=200.0, T=60.0, tilt=(0.3, -0.5, 1.1)):
    """A phone mounted with roll/pitch/yaw ``tilt``: level-frame truth and body-frame samples."""
    t = np.arange(0.0, T, 1.0 / rate)
    acc_l = np.column_stack([0.8 * np.sin(2 * np.pi * 0.5 * t), 0.3 * np.sin(2 * np.pi * 0.31 * t),
                             0.4 * np.sin(2 * np.pi * 1.5 * t)])
    gyr_l = np.column_stack([0.02 * np.sin(2 * np.pi * 1.2 * t), 0.01 * np.cos(2 * np.pi * 0.9 * t),
                             0.05 * np.sin(2 * np.pi * 0.03 * t)])
    mount = Rotation.from_euler("ZYX", tilt[::-1])  # b -> vehicle-level
    acc_b = mount.apply(acc_l + [0.0, 0.0, 9.81], inverse=True)
    gyr_b = mount.apply(gyr_l, inverse=True)
    return t, acc_b + rng.normal(0, 0.05, acc_b.shape), gyr_b, acc_l


def test_shapes_and_windows(rng):
    t, a, g, _ = _tilted_drive(rng)
    out = preprocess_uniform(t, a, g)
    assert out.windows.shape == (int(60 / 2), 40, 6)
    np.testing.assert_allclose(np.diff(out.t_start_s), 2.0)
    np.testing.assert_allclose(np.diff(out.time_s), 0.05, atol=1e-12)


def test_level_frame_has_z_along_gravity(rng):
    # P on a tilted phone equals P on a flat one up to a yaw: same vertical, same horizontal norm
    quiet = np.random.default_rng(0)
    t, a, g, _ = _tilted_drive(quiet, tilt=(0.3, -0.5, 1.1))
    t, a0, g0, _ = _tilted_drive(np.random.default_rng(0), tilt=(0.0, 0.0, 0.0))
    tilted, flat = preprocess_uniform(t, a, g), preprocess_uniform(t, a0, g0)
    late = tilted.time_s > 10
    z, z0 = tilted.signals[late, 2], flat.signals[late, 2]
    assert np.sqrt(np.mean((z - z0) ** 2)) < 0.03
    h = np.hypot(tilted.signals[late, 0], tilted.signals[late, 1])
    h0 = np.hypot(flat.signals[late, 0], flat.signals[late, 1])
    assert np.sqrt(np.mean((h - h0) ** 2)) < 0.03
    assert abs(np.mean(z)) < 0.03   # gravity removed (to 0.3 % of g)
    # the vertical channel carries the 1.5 Hz, 0.4 m/s² heave (0.28 RMS), the horizontal the rest
    assert np.std(z) == pytest.approx(0.4 / np.sqrt(2), abs=0.03)


def test_streaming_equals_batch_bit_for_bit(rng):
    t, a, g, _ = _tilted_drive(rng, rate=197.3, T=30.0)
    batch = preprocess_uniform(t, a, g)
    sp = StreamingPreprocessor((t.size - 1) / (t[-1] - t[0]), t[0])
    chunks = np.cumsum(rng.integers(1, 400, size=200))
    chunks = chunks[chunks < t.size]
    wins, sigs = [], []
    for lo, hi in zip(np.r_[0, chunks], np.r_[chunks, t.size]):
        res = sp.push(a[lo:hi], g[lo:hi])
        wins.append(res.windows)
        sigs.append(res.signals)
    np.testing.assert_array_equal(np.concatenate(sigs), batch.signals)
    np.testing.assert_array_equal(np.concatenate(wins), batch.windows)


@pytest.mark.parametrize("rate", [10.0, 20.0, 99.6, 200.0, 420.0, 500.0])
def test_any_rate_from_10_to_500_hz(rng, rate):
    t, a, g, _ = _tilted_drive(rng, rate=rate, T=20.0)
    out = preprocess_uniform(t, a, g)
    assert out.windows.shape[1:] == (40, 6)
    n_out = int(np.floor((t[-1] - t[0]) * 20 + 1e-9)) + 1   # 20 Hz samples within the data
    assert out.windows.shape[0] == n_out // 40
    assert out.windows.shape[0] >= 9
    assert np.all(np.isfinite(out.windows))


def test_rate_too_low_is_refused(rng):
    t = np.arange(0, 20, 1 / 8.0)
    z = np.zeros((t.size, 3))
    with pytest.raises(ValueError, match=r"8 Hz is too low for P: at least 10 Hz"):
        preprocess_uniform(t, z, z)
    with pytest.raises(ValueError, match="too low"):
        StreamingPreprocessor(5.0)


def test_recording_shorter_than_a_window(rng):
    t = np.arange(0, 1.5, 0.01)
    rec = Recording(t, np.tile([0, 0, 9.81], (t.size, 1)), t, np.zeros((t.size, 3)),
                    source="short/rec")
    with pytest.raises(ValueError, match=r"shorter than one 2 s window in short/rec"):
        preprocess(rec)


def test_gravity_estimate_survives_braking_and_turns(rng):
    rate = 100.0
    t = np.arange(0.0, 300.0, 1 / rate)
    tilt = Rotation.from_euler("ZYX", [0.4, 0.2, -0.3])
    # long braking and accelerating phases (3 m/s²) and turns (0.3 rad/s, 4 m/s² lateral)
    ax = np.where((t % 30) < 4, -3.0, np.where((t % 30) > 25, 2.0, 0.0))
    ay = np.where((t % 47) < 6, 4.0, 0.0)
    wz = np.where((t % 47) < 6, 0.3, 0.0)
    acc_b = tilt.apply(np.column_stack([ax, ay, np.full(t.size, 9.81)]), inverse=True)
    gyr_b = tilt.apply(np.column_stack([0 * t, 0 * t, wz]), inverse=True)
    acc_b += rng.normal(0, 0.2, acc_b.shape)
    g_b = sd.estimate_gravity(acc_b, gyr_b, rate_hz=rate)
    true_b = tilt.apply([0.0, 0.0, 9.81], inverse=True)
    angle = np.arccos(np.dot(g_b, true_b) / np.linalg.norm(g_b) / np.linalg.norm(true_b))
    naive = np.arccos(np.dot(acc_b.mean(0), true_b) / np.linalg.norm(acc_b.mean(0)) / 9.81)
    assert angle < 0.5 * sd.DEG   # 0.5 deg leaks 0.09 m/s² of gravity into the horizontal
    assert naive > 3 * angle   # the plain mean is pulled by the manoeuvres
    out = preprocess_uniform(t, acc_b, gyr_b)
    final = out.gravity_b[-1]
    assert np.arccos(np.dot(final, true_b) / np.linalg.norm(final) / 9.81) < 0.5 * sd.DEG


def test_config_validation():
    with pytest.raises(ValueError, match="whole number of samples"):
        PreprocessConfig(window_s=2.01)
    with pytest.raises(ValueError, match="cutoff_hz must be a positive number"):
        PreprocessConfig(cutoff_hz=-1.0)
    assert PreprocessConfig(window_s=3.0, stride_s=1.0).window_samples == 60


def _static_tilt_with_vibration(rng, rate=200.0, T=40.0, g=9.81):
    t = np.arange(0.0, T, 1.0 / rate)
    vib = np.column_stack([0.3 * np.sin(2 * np.pi * 3.0 * t), 0.2 * np.sin(2 * np.pi * 7.0 * t + 1.0),
                           0.4 * np.sin(2 * np.pi * 5.0 * t) + 0.3 * np.sin(2 * np.pi * 30.0 * t)])
    tilt = Rotation.from_euler("ZYX", [0.7, -0.4, 0.25])            # phone -> level
    acc_b = tilt.apply(vib + [0.0, 0.0, g], inverse=True) + rng.normal(0, 0.02, vib.shape)
    return t, acc_b, rng.normal(0, 0.002, vib.shape), tilt


def _independent_p(t, acc_b, tilt, t_out, rate=200.0):
    """P written out with scipy on the whole array: the same causal Butterworth (order 4,
    10 Hz, started from the first sample), linear interpolation onto the 20 Hz clock, and
    the true tilt's rotation to the level frame."""
    sos = signal.butter(4, 10.0, btype="low", fs=rate, output="sos")
    zi = signal.sosfilt_zi(sos)[:, :, None] * acc_b[0][None, None, :]
    a_f, _ = signal.sosfilt(sos, acc_b, axis=0, zi=zi)
    return tilt.apply(np.column_stack([np.interp(t_out, t, a_f[:, k]) for k in range(3)]))


def test_batch_p_against_an_independent_implementation(rng):
    # P estimates the tilt from its quasi-static samples instead of knowing it; once it has
    # some seconds of them, its level-frame signals are the independent ones (the vertical
    # channel about its mean: see the next test for the mean). P's level frame keeps the
    # phone's heading, so the horizontal channels are compared by magnitude.
    t, acc_b, gyr_b, tilt = _static_tilt_with_vibration(rng)
    out = preprocess_uniform(t, acc_b, gyr_b)
    a_l = _independent_p(t, acc_b, tilt, out.time_s)
    late = out.time_s > 15.0      # the gravity estimate still creeps before (see the next test)
    z, ref_z = out.signals[late, 2], a_l[late, 2]
    assert np.max(np.abs((z - z.mean()) - (ref_z - ref_z.mean()))) < 0.03
    assert np.max(np.abs(np.hypot(out.signals[late, 0], out.signals[late, 1])
                         - np.hypot(a_l[late, 0], a_l[late, 1]))) < 0.05
    # the 30 Hz tone is gone (above P's 10 Hz cut-off); the 5 Hz one is kept
    spec = np.abs(np.fft.rfft(z - z.mean()))
    f = np.fft.rfftfreq(z.size, 1 / 20.0)
    assert spec[np.argmin(np.abs(f - 5.0))] > 20 * spec[np.argmin(np.abs(f - 10.0))]


def _vibrating_static_phone(rng, kind, rate=200.0, T=60.0, g=9.81, tilt=(0.7, -0.4, 0.25)):
    """A still phone under zero-mean vibration of three kinds (level frame), and its tilt."""
    t = np.arange(0.0, T, 1.0 / rate)
    if kind == "tones":
        return _static_tilt_with_vibration(rng, rate, T, g)
    sos = signal.butter(2, [2.0, 15.0], btype="band", fs=rate, output="sos")
    vib = signal.sosfilt(sos, rng.normal(0.0, 1.0, (t.size, 3)), axis=0)
    vib *= 1.0 / vib.std(axis=0)                   # 1 m/s² RMS on every axis
    if kind == "skewed":                           # one-sided jolts (potholes) on z, mean removed
        jolts = np.where(rng.random(t.size) < 0.01, rng.exponential(4.0, t.size), 0.0)
        vib[:, 2] += signal.sosfilt(sos, jolts) - 0.0
    vib -= vib.mean(axis=0)
    rot = tilt if isinstance(tilt, Rotation) else Rotation.from_euler("ZYX", tilt)
    acc_b = rot.apply(vib + [0.0, 0.0, g], inverse=True) + rng.normal(0, 0.02, vib.shape)
    return t, acc_b, rng.normal(0, 0.002, vib.shape), rot


@pytest.mark.parametrize("kind", ["tones", "broadband", "skewed"])
def test_p_vertical_channel_has_no_offset_under_vibration(rng, kind):
    # Vibration is zero-mean, so the vertical channel must be too. The old per-sample test
    # on the specific force's norm kept the samples whose vibration pointed one way: the
    # gravity estimate came out 1.2 % long with these tones (9.93 for 9.81), 9.89 under
    # 1 m/s² of broadband vibration and 9.68 with one-sided jolts.
    t, acc_b, gyr_b, tilt = _vibrating_static_phone(rng, kind)
    out = preprocess_uniform(t, acc_b, gyr_b)
    late = out.time_s > 5.0
    assert abs(out.signals[late, 2].mean()) < 0.02
    assert abs(np.linalg.norm(out.gravity_b[-1]) - 9.81) < 0.02


def test_one_signed_accelerations_do_not_tilt_the_level_frame(rng):
    # The car sets off gently (1.5 m/s² for 10 s), cruises for 40 s, brakes hard (3 m/s² for
    # 5 s) and stands for 10 s, again and again, from a stop. A test second order in the
    # horizontal acceleration lets the gentle phases through (the norm grows by 0.11 m/s²
    # only) but not the hard ones, which point the other way: the old per-sample test
    # (0.4 m/s²) kept every set-off and no braking, and its estimate leant forward by up to
    # 4.2 deg (2.7 deg after 30 s).
    rate = 100.0
    t = np.arange(0.0, 260.0, 1 / rate)
    tilt = Rotation.from_euler("ZYX", [0.9, 0.15, -0.2])
    ph = (t + 55.0) % 65.0
    ax = np.where(ph < 10.0, 1.5, np.where((ph >= 50.0) & (ph < 55.0), -3.0, 0.0))
    sos = signal.butter(2, [2.0, 15.0], btype="band", fs=rate, output="sos")
    vib = signal.sosfilt(sos, rng.normal(0.0, 1.0, (t.size, 3)), axis=0)
    vib *= 0.5 / vib.std(axis=0)
    acc_b = tilt.apply(vib + np.column_stack([ax, 0 * t, np.full(t.size, 9.81)]), inverse=True)
    gyr_b = rng.normal(0.0, 0.003, acc_b.shape)
    true_b = tilt.apply([0.0, 0.0, 1.0], inverse=True)
    out = preprocess_uniform(t, acc_b, gyr_b)
    g = out.gravity_b[out.time_s > 5.0]
    worst = np.degrees(np.max(np.arccos(np.clip(g @ true_b / np.linalg.norm(g, axis=1), -1, 1))))
    assert worst < 0.5    # blocks that straddle a set-off and cruising still get in
    g_all = sd.estimate_gravity(acc_b, gyr_b, rate_hz=rate)
    assert np.degrees(np.arccos(g_all @ true_b / np.linalg.norm(g_all))) < 0.3


def _grid_orientations():
    """Phone orientations on a 30 deg grid of roll and pitch (every gravity direction, the
    six axes exactly among them), with a yaw."""
    out = []
    for roll in np.arange(-180, 180, 30):
        for pitch in np.arange(-90, 91, 30):
            out.append(Rotation.from_euler("ZYX", [37.0, pitch, roll], degrees=True))
    return out


def test_level_rotation_has_no_singular_orientation():
    # With roll-then-pitch levelling, gravity along x (an upright phone in landscape) and a
    # 0.1 m/s² change swing the horizontal axes by up to 90 deg. The minimal rotation onto
    # the nearest axis moves the level frame by about the angle the gravity moved.
    rng = np.random.default_rng(3)
    for rot in _grid_orientations():
        g_b = rot.apply([0.0, 0.0, 9.81], inverse=True)
        mat = sd.level_rotation(g_b)
        np.testing.assert_allclose(mat @ g_b, [0.0, 0.0, 9.81], atol=1e-9)
        np.testing.assert_allclose(mat @ mat.T, np.eye(3), atol=1e-12)
        axis = sd.nearest_axis(g_b)
        for _ in range(5):
            d = rng.normal(size=3)
            d *= 0.1 / np.linalg.norm(d)
            moved = sd.level_rotation(g_b + d, axis)
            turn = np.degrees(Rotation.from_matrix(moved @ mat.T).magnitude())
            assert turn < 1.0    # 0.1 m/s² is 0.58 deg of gravity direction


@pytest.mark.parametrize("rot", _grid_orientations()[::5])
def test_p_levels_a_phone_in_any_orientation(rng, rot):
    t, acc_b, gyr_b, _ = _vibrating_static_phone(rng, "broadband", T=20.0, tilt=rot)
    out = preprocess_uniform(t, acc_b, gyr_b)
    late = out.time_s > 3.0
    assert abs(out.signals[late, 2].mean()) < 0.03
    # the level-frame vibration: 1 m/s² RMS on each axis before P's 10 Hz low-pass
    assert 0.7 < out.signals[late, 2].std() < 1.1
    assert 0.7 < out.signals[late, 0].std() < 1.1 and 0.7 < out.signals[late, 1].std() < 1.1


def test_p_relevels_after_the_phone_moves_in_its_holder(rng):
    # The phone turns by 25 deg in its holder at 60 s: P must find it, restart its gravity
    # estimate from the new attitude, and level again, without a reset in between.
    rate = 100.0
    t = np.arange(0.0, 150.0, 1 / rate)
    before = Rotation.from_euler("ZYX", [0.3, 0.1, -0.2])
    after = Rotation.from_euler("ZYX", [0.3, 0.1 + np.radians(25.0), -0.2])
    sos = signal.butter(2, [2.0, 15.0], btype="band", fs=rate, output="sos")
    vib = signal.sosfilt(sos, rng.normal(0.0, 1.0, (t.size, 3)), axis=0)
    vib *= 0.5 / vib.std(axis=0)
    f_l = vib + [0.0, 0.0, 9.81]
    acc_b = np.where((t < 60.0)[:, None], before.apply(f_l, inverse=True), after.apply(f_l, inverse=True))
    gyr_b = rng.normal(0.0, 0.003, acc_b.shape)
    out = preprocess_uniform(t, acc_b, gyr_b)
    assert out.remounts_s.size == 1 and 60.0 <= out.remounts_s[0] <= 62.0   # the first 2 s block after it
    # the phone surely lay in its new attitude from the end of the first block that showed it
    assert out.settled_s.size == 1 and 60.0 < out.settled_s[0] <= out.remounts_s[0] + 4.0
    true_after = after.apply([0.0, 0.0, 1.0], inverse=True)
    g = out.gravity_b[-1]
    assert np.degrees(np.arccos(g @ true_after / np.linalg.norm(g))) < 0.3
    late = out.time_s > out.remounts_s[0] + 5 * 2.0 + 1.0   # found 5 blocks after it
    assert abs(out.signals[late, 2].mean()) < 0.03
    # the streaming form finds it at the same time, whatever the chunks
    sp = StreamingPreprocessor(rate, 0.0)
    found = np.concatenate([sp.push(acc_b[i:i + 777], gyr_b[i:i + 777]).remounts_s
                            for i in range(0, t.size, 777)])
    np.testing.assert_array_equal(found, out.remounts_s)
    sp = StreamingPreprocessor(rate, 0.0)
    settled = np.concatenate([sp.push(acc_b[i:i + 777], gyr_b[i:i + 777]).settled_s
                              for i in range(0, t.size, 777)])
    np.testing.assert_array_equal(settled, out.settled_s)
    # the same drive without the move: none found
    steady = preprocess_uniform(t, before.apply(f_l, inverse=True), gyr_b)
    assert steady.remounts_s.size == 0


def test_the_level_frame_axis_comes_from_the_first_quasi_static_block(rng):
    # the phone lies face down for the first second, is then turned over and put in its
    # holder: the level frame must not keep the axis of that first second (gravity would
    # then sit opposite it, where the rotation onto it is singular)
    rate = 100.0
    t = np.arange(0.0, 30.0, 1 / rate)
    up = Rotation.from_euler("ZYX", [0.2, 0.1, 0.05])
    f_l = np.tile([0.0, 0.0, 9.81], (t.size, 1)) + rng.normal(0, 0.05, (t.size, 3))
    acc_b = up.apply(f_l, inverse=True)
    acc_b[t < 1.0] = [0.0, 0.0, -9.81]
    out = preprocess_uniform(t, acc_b, rng.normal(0, 0.002, acc_b.shape))
    late = out.time_s > 5.0
    z = out.signals[late, 2]
    assert abs(z.mean()) < 0.02
    # the level frame turns by no more than the gravity estimate does between samples
    g = out.gravity_b[late]
    mats = sd.level_rotation(g, sd.nearest_axis(g[-1]))
    steps = Rotation.from_matrix(mats[1:] @ np.transpose(mats[:-1], (0, 2, 1))).magnitude()
    assert np.degrees(steps.max()) < 0.5


def test_a_drive_that_mostly_sets_off_on_its_straights_keeps_its_level(rng):
    # Short stops, each followed by 20 s of setting off at 1 m/s² without a turn, and the
    # braking in turns (the blocks rotate, so no gravity is taken from them): most blocks
    # without rotation accelerate, so their median norm is an accelerating one (0.05 m/s²
    # above |g|), and a test against it takes the set-offs as quasi-static and the stops as
    # not: the estimate leant 5.7 deg forward. The stops shake less than the driving (the
    # road's vibration; an engine's idle lies above P's 10 Hz): against the norm of the
    # quietest blocks, the stops' gravity holds
    rate = 50.0
    t = np.arange(0.0, 300.0, 1 / rate)
    tilt = Rotation.from_euler("ZYX", [0.4, -0.3, 0.25])
    ph = t % 30.0
    ax = np.where((ph >= 4.0) & (ph < 24.0), 1.0, np.where(ph >= 24.0, -2.0, 0.0))
    wz = np.where(ph >= 24.0, 0.3, 0.0)          # braking into a turn
    sos = signal.butter(2, [2.0, 15.0], btype="band", fs=rate, output="sos")
    vib = signal.sosfilt(sos, rng.normal(0.0, 1.0, (t.size, 3)), axis=0)
    vib *= np.where(ph < 4.0, 0.01, 0.3)[:, None] / vib.std(axis=0)
    acc_b = tilt.apply(vib + np.column_stack([ax, 0 * t, np.full(t.size, 9.81)]), inverse=True)
    gyr_b = tilt.apply(np.column_stack([0 * t, 0 * t, wz]) + rng.normal(0.0, 0.003, (t.size, 3)), inverse=True)
    true_b = tilt.apply([0.0, 0.0, 1.0], inverse=True)
    out = preprocess_uniform(t, acc_b, gyr_b)
    g = out.gravity_b[out.time_s > 10.0]
    worst = np.degrees(np.max(np.arccos(np.clip(g @ true_b / np.linalg.norm(g, axis=1), -1, 1))))
    assert worst < 1.0
    assert out.remounts_s.size == 0
    g_all = sd.estimate_gravity(acc_b, gyr_b, rate_hz=rate)
    assert np.degrees(np.arccos(g_all @ true_b / np.linalg.norm(g_all))) < 0.5
