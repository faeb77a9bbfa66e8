"""What the front end's dead-reckoned speed is worth: its calibration against the truth
(fusion.evaluate) and its distance scale learned from the training drives' labels (fusion.speed_scale)."""
import numpy as np
import pytest


def test_front_end_speed_calibration_figures():
    from fusion.evaluate import DriveResult, front_end_speed_calibration

    def drive(name, err, sd):
        r = DriveResult(name, np.zeros(len(err)), np.zeros(len(err)))
        r.speed_error, r.speed_sd = np.asarray(err, float), np.asarray(sd, float)
        return r

    # errors of 1 and 3 m/s with sds 2 and 1: z 0.5 and 3; a window of unknown speed (sd 30)
    # counts in the error but not in z
    res = [drive("a", [1.0, -3.0], [2.0, 1.0]), drive("b", [10.0], [30.0]), DriveResult("c", np.zeros(0), np.zeros(0))]
    f = front_end_speed_calibration(res)
    assert f["n_windows"] == 3
    assert f["rms_error_mps"] == pytest.approx(np.sqrt((1 + 9 + 100) / 3))
    assert f["z_rms"] == pytest.approx(np.sqrt((0.25 + 9) / 2))
    assert f["unknown_share"] == pytest.approx(1 / 3)
    assert f["median_sd_mps"] == pytest.approx(2.0)
    assert set(f["z_rms_per_drive"]) == {"a"}
    assert front_end_speed_calibration([DriveResult("c", np.zeros(0), np.zeros(0))]) == {}


def test_dead_reckoning_scale_is_shrunk_as_far_as_its_drives_leave_it_uncertain():
    """A random-effects mean (fusion.speed_scale.shrunk_scale): one short drive's ratio is
    mostly that drive's error and moves the scale a little; many drives that agree set it."""
    from fusion.speed_scale import MIN_SCALE_SPREAD, ONE_DRIVE_SPREAD, SCALE_PRIOR_SD, shrunk_scale

    one, sd_one = shrunk_scale([0.94], [1500.0])
    sd = ONE_DRIVE_SPREAD / np.sqrt(1.5)
    w = SCALE_PRIOR_SD ** 2 / (SCALE_PRIOR_SD ** 2 + sd ** 2)
    assert one == pytest.approx(1 - 0.06 * w) and 0.96 < one < 0.98
    assert sd_one == pytest.approx(np.sqrt(sd ** 2 + 1 / (1 / sd ** 2 + 1 / SCALE_PRIOR_SD ** 2)) / one)
    assert shrunk_scale([1.06], [1500.0])[0] == pytest.approx(2 - one)           # either side alike
    # a long drive says more of its vehicle than a short one
    assert abs(shrunk_scale([0.94], [6000.0])[0] - 0.94) < abs(one - 0.94)
    # forty drives that agree: the scale is theirs, the spread theirs
    r = 1.046 + 0.02 * np.random.default_rng(0).standard_normal(40)
    many, spread = shrunk_scale(r, np.full(40, 6000.0))
    assert many == pytest.approx(np.mean(r), abs=0.002) and MIN_SCALE_SPREAD <= spread < 0.032
    # two short drives that agree say no more than the rule for their length; a third drive
    # that failed (its dead reckoning 3 times the labels) is left out
    two = shrunk_scale([0.94, 0.94], [1500.0, 1500.0])
    assert 0.94 < two[0] < one and two[1] == pytest.approx(np.sqrt(sd ** 2 + 1 / (2 / sd ** 2 + 1 / SCALE_PRIOR_SD ** 2)) / two[0])
    assert shrunk_scale([0.94, 0.94, 3.0], [1500.0, 1500.0, 1500.0]) == two
    assert shrunk_scale([3.0], [1500.0]) == (1.0, 0.1)
    with pytest.raises(ValueError, match="length"):
        shrunk_scale([1.0, 1.1], [1000.0])


def test_a_drive_whose_speed_is_unknown_at_first_still_teaches_the_scale(monkeypatch):
    """fusion.speed_scale.dead_reckoning_scale: a drive that sets off rolling has no speed until
    its first turn (its sd UNKNOWN_SPEED_SD); the steps after give its ratio. It was left out
    whole, so a user whose drives all start moving learned no scale."""
    import strapdown as sd
    from fusion import speed_scale
    from strapdown.speed_filter import UNKNOWN_SPEED_SD

    t = np.arange(0.0, 300.0, 0.05)
    v_true = np.full(t.size, 12.0)
    v = 1.08 * v_true
    sdv = np.full(t.size, 1.0)
    first = t < 60.0
    v[first], sdv[first] = 0.0, UNKNOWN_SPEED_SD            # the guess, then the turn's reading
    monkeypatch.setattr(speed_scale, "front_end_speed",
                        lambda *a, **k: sd.SpeedSamples(t, v, sdv, np.zeros(t.size, bool)))
    tw = np.arange(1.0, 299.0, 1.0)
    sw = 12.0 * tw
    scale, spread = speed_scale.dead_reckoning_scale([object()], sw, tw, [tw.size])
    ref = speed_scale.shrunk_scale([1.08], [12.0 * (298.0 - 60.0)])
    assert scale == pytest.approx(ref[0], abs=2e-3) and scale > 1.03
    assert spread == pytest.approx(ref[1], abs=2e-3)
    # all of it unknown: nothing learned
    sdv[:] = UNKNOWN_SPEED_SD
    assert speed_scale.dead_reckoning_scale([object()], sw, tw, [tw.size]) == (1.0, 0.1)
