"""An accelerometer at its full scale: the clipped samples are found, and the dead
reckoning's speed says it does not know the force there."""
import numpy as np
import pytest

import strapdown as sd
import strapdown.speed_filter as sfm
from strapdown.rotations import level_rotation
from strapdown.saturation import MIN_FULL_SCALE_MPS2, SaturationDetector, forward_share, saturated_samples

G = 9.81
FULL_SCALE = 8 * 9.80665     # a ±8 g phone


def test_clipped_samples_are_found_whatever_the_chunks():
    rng = np.random.default_rng(3)
    a = rng.normal(0.0, 35.0, (5000, 3))
    a[:, 2] += G
    # each axis and side clips at its own full scale (a calibrated phone's offsets move them)
    hi, lo = np.array([FULL_SCALE, FULL_SCALE - 0.4, FULL_SCALE - 0.2]), -np.array([FULL_SCALE - 0.3, FULL_SCALE, 78.0])
    clipped = (a >= hi) | (a <= lo)
    a = np.clip(a, lo, hi)
    flags = saturated_samples(a)
    # every clipped sample of each axis and side is flagged but its first, and no other
    expect = clipped.copy()
    for k in range(3):
        for side in (a[:, k] >= hi[k], a[:, k] <= lo[k]):
            expect[np.flatnonzero(side)[:1], k] = False
    assert flags.shape == a.shape and clipped.sum() > 300
    np.testing.assert_array_equal(flags, expect)
    det, parts = SaturationDetector(), []
    for lo_i, hi_i in ((0, 1), (1, 1), (1, 8), (8, 1234), (1234, 5000)):
        parts.append(det.push(a[lo_i:hi_i]))
    np.testing.assert_array_equal(np.concatenate(parts), flags)
    # an unclipped 6 g vibration whose peaks grow and shrink is no full scale, nor a car's
    # phone that never nears the smallest full scale believed
    t = np.arange(0.0, 60.0, 1 / 421.0)
    shake = 6 * 9.81 * np.sin(2 * np.pi * 14.0 * t) * (1 + 0.3 * np.sin(0.1 * t))
    loud = np.column_stack([shake, 0 * t, G + 0 * t]) + 0.02 * rng.normal(size=(t.size, 3))
    assert saturated_samples(loud).mean() < 1e-4
    quiet = np.clip(rng.normal(0.0, 3.0, (5000, 3)), -0.9 * MIN_FULL_SCALE_MPS2, 0.9 * MIN_FULL_SCALE_MPS2)
    assert not saturated_samples(quiet).any()
    assert SaturationDetector().push(np.zeros((0, 3))).shape == (0, 3)
    with pytest.raises(ValueError, match="NaN"):
        saturated_samples(np.full((3, 3), np.nan))


def _shaken_drive(fs=200.0, pitch=np.radians(40.0), clip=True):
    """Two starts and stops (0-5 s and 20-25 s standing, 7 m/s between), then 7 m/s from
    30 s to the end at 60 s; from 35 to 45 s a 14 Hz vertical shake of 110 m/s² that clips
    the phone's axis nearest the vertical on its upper side (the phone pitched 40° in its
    holder); returns the time, the body-frame accelerometer and gyroscope, the true speed
    and the mounting."""
    t = np.arange(0.0, 60.0, 1.0 / fs)
    a_fwd = 1.4 * (((t >= 5) & (t < 10)) | ((t >= 25) & (t < 30))) - 1.4 * ((t >= 15) & (t < 20))
    v = np.cumsum(a_fwd) / fs
    shake = np.where((t >= 35) & (t < 45), 110.0, 0.0) * np.sin(2 * np.pi * 14.0 * t)
    rng = np.random.default_rng(5)
    moving = v > 0.3                  # the road's own vibration while moving
    f_v = np.column_stack([a_fwd, np.zeros_like(t), G + shake]) + (0.02 + 0.8 * moving[:, None]) * \
        rng.normal(size=(t.size, 3))
    c, s = np.cos(pitch), np.sin(pitch)
    mat_vb = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])   # phone -> vehicle
    acc = f_v @ mat_vb                                                # (rows: mat_vb.T @ f_v)
    acc = np.clip(acc, -FULL_SCALE, FULL_SCALE) if clip else acc
    gyr = (0.001 + 0.03 * moving[:, None]) * rng.normal(size=(t.size, 3))
    g_b = mat_vb.T @ np.array([0.0, 0.0, G])
    mat_lb = level_rotation(g_b)
    fwd_l = mat_lb @ mat_vb.T @ np.array([1.0, 0.0, 0.0])
    mount = sd.MountingEstimate(g_b, mat_lb, float(np.arctan2(fwd_l[1], fwd_l[0])), "straights+starts", t.size,
                                yaw_sd_rad=np.radians(1.0))
    np.testing.assert_allclose(mount.mat_vb, mat_vb, atol=1e-9)
    return t, acc, gyr, v, mount


@pytest.mark.parametrize("aware", [True, False])
def test_a_clipping_accelerometer_widens_the_speeds_sigma(monkeypatch, aware):
    t, acc, gyr, v, mount = _shaken_drive()
    sat = saturated_samples(acc)
    # what the clipping takes off the mean along z, per unit share of clipped samples (the
    # figures SpeedFilter.SAT_FORCE_MPS2 rests on)
    shaking = (t >= 35) & (t < 45)
    lost = np.mean(_shaken_drive(clip=False)[1][shaking, 2] - acc[shaking, 2])
    assert 1.3 < lost < 1.9 and 7.0 < lost / sat[shaking, 2].mean() < 11.0
    # the axis nearest the vertical (z, 40° from it) clips, on its upper side
    assert 0.15 < sat[(t >= 35) & (t < 45), 2].mean() < 0.22 and not sat[t < 35].any()
    assert sat[:, 0].mean() < 0.01 and not sat[:, 1].any()
    assert np.mean(acc[sat[:, 2], 2] > 0) > 0.95
    # as much of it as z points forward (sin 40°) reaches the forward axis; a phone lying
    # flat (z up) would lose nothing forward
    z_only = sat * [False, False, True]
    np.testing.assert_allclose(forward_share(z_only, mount.mat_vb), np.sin(np.radians(40.0)) * sat[:, 2], atol=1e-12)
    assert not forward_share(z_only, np.eye(3)).any()
    if not aware:     # the filter as it was: the clipped force taken at face value
        monkeypatch.setattr(sfm.SpeedFilter, "SAT_FORCE_MPS2", 0.0)
    still = sd.calibrate_stillness(t, acc, gyr)
    res = sd.along_route_dead_reckoning(t, acc, gyr, mounting=mount, stillness=still)
    i_before, i_after = np.searchsorted(t, [34.5, 45.5])
    err, sig = res.speed_mps - v, res.speed_sd_mps
    assert abs(err[i_before]) < 0.5 and sig[i_before] < 2.0
    # the clipping loses about 1.6 m/s² off the upper peaks (a one-signed loss), which the
    # forward axis reads as a deceleration: the speed ends the 10 s some 7 m/s low
    assert -8.0 < err[i_after] < -5.0
    if aware:
        assert abs(err[i_after]) < 2.0 * sig[i_after] and sig[i_after] > 3.0 * sig[i_before]
    else:         # measured: 6.9 m/s off with a sigma of 2.0 m/s
        assert abs(err[i_after]) > 3.0 * sig[i_after]
    # the streaming dead reckoning, in any chunks, gives the batch one's speed and sigma
    stream = sd.StreamingAlongRouteDR(200.0, mount, t0_s=t[0], initial_speed_sd=0.1, stillness=still)
    outs, i = [], 0
    for n in (1, 333, 4000, 7, 10 ** 6):
        outs.append(stream.push(acc[i:i + n], gyr[i:i + n]))
        i += n
    outs.append(stream.flush())
    ts, vs, sds = (np.concatenate([getattr(o, f) for o in outs]) for f in ("time_s", "speed_mps", "speed_sd_mps"))
    span = (ts >= 34.0) & (ts <= 50.0)      # before, through and after the shake
    np.testing.assert_allclose(sds[span], np.interp(ts[span], t, sig), rtol=0.05)
    np.testing.assert_allclose(vs[span], np.interp(ts[span], t, res.speed_mps), atol=0.2)
