"""The streaming front end on the tiny simulated campaign (fusion.frontend): the mounting's warm-up and
its bias pass, a wrong start-based sign put right at the first turns, a first yaw refined, and the
dead reckoning begun again after a remount."""
import numpy as np
import pytest

from fusion.frontend import TURN_SIGNED


def test_the_warm_up_teaches_its_own_start_the_bias_its_levelling_leaves(tiny_campaign, monkeypatch):
    # The front end levels with the gravity of its warm-up's straights, where a drive that
    # set off from rest was accelerating on average (and climbing or descending as the
    # road's grade goes): a forward bias the filter learns only at the next stop or echo.
    # The warm-up's samples go once through a dead reckoning of their own, and the bias it
    # learned is the prior of the one that runs. (Measured on this campaign, RMS speed error
    # over the first 40 s, mean over the 9 drives: 0.92 m/s with, 1.38 without; on a flat
    # world, SIM_VERSION 9, the first 40 s' scale over the rest's was 0.976 with, 0.885 without)
    import fusion.frontend as fe
    from fusion.frontend import front_end_speed

    def early_error():
        out = []
        for d in tiny_campaign.drives:
            rec, tr = tiny_campaign.recording(d), tiny_campaign.truth(d)
            sp = front_end_speed(rec, 60.0)
            vt = np.interp(sp.time_s, tr.time_s, tr.speed_mps)
            early = (sp.time_s - sp.time_s[0] < 40) & (vt > 2)
            out.append(np.sqrt(np.mean((sp.speed_mps - vt)[early] ** 2)))
        return np.array(out)

    with_pass = early_error()
    monkeypatch.setattr(fe, "WARMUP_BIAS_PASS", False)
    without = early_error()
    assert with_pass.mean() < 0.8 * without.mean(), (with_pass, without)
    assert np.median(with_pass) < np.median(without)


def _test_drive_imu(trained, k):
    """(campaign, positioner, rate, uniform-clock samples, their times) of test drive ``k``."""
    c, pos = trained
    rec = c.recording(c.split("test")[k])
    imu = rec.aligned(rec.accel_rate_hz)
    return c, pos, rec.accel_rate_hz, imu, imu.time_s


def _track(rate, accel_b, gyro_b, t0_s, chunk=None):
    """The front end's speed track of these samples, pushed in chunks of ``chunk`` (all at once
    by default), with a 20 s warm-up."""
    from fusion.frontend import SpeedTrack

    tr = SpeedTrack(rate, t0_s=t0_s, warmup_s=20.0)
    step = chunk or accel_b.shape[0]
    for i in range(0, accel_b.shape[0], step):
        tr.push(accel_b[i:i + step], gyro_b[i:i + step])
    tr.flush()
    return tr


def _alter_first_warm_up(monkeypatch, t_first, change):
    """Make the front end's first warm-up (the one starting at ``t_first``) give
    ``change(mounting)``; returns the real warm-up function."""
    import fusion.frontend as fe_mod

    real = fe_mod.warmup_mounting

    def altered(t0, rate_hz, a, w, n_use, **kw):
        found = real(t0, rate_hz, a, w, n_use, **kw)
        if found is None or t0 > t_first + 1e-9:
            return found
        return change(found[0]), found[1]

    monkeypatch.setattr(fe_mod, "warmup_mounting", altered)
    return real


def test_front_end_puts_a_wrong_start_based_sign_right_at_the_first_turns(trained, monkeypatch):
    # The first warm-up's forward sign came from the starts and is wrong (the mounting turned
    # by 180 deg, as on the simulated car drive that got lost): the sign check finds the turns,
    # starts the dead reckoning again there with their mounting, and from then on the speeds
    # follow those of the right mounting; any chunking gives the same.

    c, pos, rate, imu, t = _test_drive_imu(trained, 1)        # 120 s, its turns well after the first 20 s

    def run(chunk=None):
        return _track(rate, imu.accel_b, imu.gyro_b, float(t[0]), chunk)

    right = run()
    assert right.sign_restarts_s == []          # its start-based sign was right: the turns agree
    _alter_first_warm_up(monkeypatch, float(t[0]),
                         lambda m: m._replace(yaw_rad=m.yaw_rad + np.pi, method="straights+starts"))
    wrong = run()
    assert len(wrong.sign_restarts_s) == 1 and wrong.mounting.method in TURN_SIGNED
    r_s = wrong.sign_restarts_s[0]
    assert t[0] + 20.0 < r_s < t[-1] - 20.0
    assert abs(np.angle(np.exp(1j * (wrong.mounting.yaw_rad - right.mounting.yaw_rad)))) < np.radians(10)
    # after the restart (its speed unknown at first) the speeds settle on the right ones
    late = wrong.time_s > r_s + 20.0
    v_right = np.interp(wrong.time_s[late], right.time_s, right.speed_mps)
    assert late.sum() > 100 and np.median(np.abs(wrong.speed_mps[late] - v_right)) < 1.5
    # before it, the wrong sign: the speeds are not the right ones
    early = (wrong.time_s > t[0] + 21.0) & (wrong.time_s < r_s)
    assert np.median(np.abs(wrong.speed_mps[early] - np.interp(wrong.time_s[early], right.time_s, right.speed_mps))) > 1.5
    for chunk in (333, 1000):
        ch = run(chunk)
        assert ch.sign_restarts_s == wrong.sign_restarts_s
        np.testing.assert_allclose(ch.speed_mps, wrong.speed_mps, atol=1e-9)


def test_front_end_refines_a_first_warm_up_yaw_that_is_off(trained, monkeypatch):
    # The first warm-up's yaw is 20 deg off, its sign right (as the first minute of the real
    # export rsq_q3-01 gave): every REFINE_S the mounting is taken again from all samples
    # since it began, its yaw put in, and the speeds after that follow those of the right
    # mounting more closely than without; any chunking gives the same.
    import fusion.frontend as fe_mod

    c, pos, rate, imu, t = _test_drive_imu(trained, 1)

    def run(chunk=None):
        return _track(rate, imu.accel_b, imu.gyro_b, float(t[0]), chunk)

    right = run()
    real = _alter_first_warm_up(monkeypatch, float(t[0]), lambda m: m._replace(yaw_rad=m.yaw_rad + np.radians(20.0)))
    refined = run()
    dyaw = lambda m: abs(np.degrees(np.angle(np.exp(1j * (m.yaw_rad - right.mounting.yaw_rad)))))
    # both runs refine from the same samples and the same levelling: the same yaw
    assert dyaw(refined.mounting) < 1e-6 and dyaw(right.mounting) == 0.0
    monkeypatch.setattr(fe_mod, "REFINE_S", 1e6)
    kept = run()
    # without refinement the first yaw stays (20 deg off that warm-up's, whose own refinement
    # in the right run moved it by a fraction of a degree)
    assert dyaw(kept.mounting) == pytest.approx(20.0, abs=1.0)
    late = refined.time_s > t[0] + 20.0 + 2 * 30.0
    err = lambda tr: np.mean(np.abs(tr.speed_mps[late] - np.interp(tr.time_s[late], right.time_s, right.speed_mps)))
    assert late.sum() > 100 and err(refined) < 0.5 * err(kept)
    monkeypatch.setattr(fe_mod, "REFINE_S", 30.0)
    for chunk in (333, 1000):
        np.testing.assert_allclose(run(chunk).speed_mps, refined.speed_mps, atol=1e-9)
    # a warm-up longer than the raw history kept (KEEP_RAW_S): 320 s standing first, where no
    # mounting can be found; the refinement's base must not depend on the chunks either
    monkeypatch.setattr(fe_mod, "warmup_mounting", real)
    still = int(round(320.0 * rate))
    k = int(round(rate))
    a_pre, w_pre = np.tile(imu.accel_b[:k], (still // k, 1)), np.tile(imu.gyro_b[:k], (still // k, 1))
    a_all, w_all = np.vstack([a_pre, imu.accel_b]), np.vstack([w_pre, imu.gyro_b])

    one = _track(rate, a_all, w_all, 0.0)
    assert one.time_s.size > 0 and one.mounting is not None
    for chunk in (100, 777):
        np.testing.assert_allclose(_track(rate, a_all, w_all, 0.0, chunk).speed_mps, one.speed_mps, atol=1e-9)


def test_front_end_starts_the_dead_reckoning_again_after_a_remount(trained, monkeypatch):
    # The phone turns by 25 deg in its holder a quarter of the way into a test drive (as a
    # step: the phone's own samples rotated from then on). The front end must find it and
    # start the dead reckoning again there with a new mounting; its window speeds after the
    # move then follow those of the unmoved drive, in one push or in chunks.
    from scipy.spatial.transform import Rotation

    from fusion.frontend import StreamingFrontEnd

    c, pos, rate, imu, t = _test_drive_imu(trained, 0)
    t_r = t[0] + (t[-1] - t[0]) / 4
    turn = Rotation.from_euler("y", 25.0, degrees=True)
    after = (t >= t_r)[:, None]
    a = np.where(after, turn.apply(imu.accel_b, inverse=True), imu.accel_b)
    w = np.where(after, turn.apply(imu.gyro_b, inverse=True), imu.gyro_b)

    found_at = {}

    def speeds(acc, gyr, chunk=None, warmup_s=20.0, reuse=False):
        fe = StreamingFrontEnd(pos, rate, t0_s=t[0], warmup_s=warmup_s)
        ev, i = [], 0
        step = chunk or t.size
        buf_a, buf_w = np.empty((step, 3)), np.empty((step, 3))
        while i < t.size:
            if reuse:      # a caller that fills one buffer again and again
                k = min(step, t.size - i)
                buf_a[:k], buf_w[:k] = acc[i:i + k], gyr[i:i + k]
                ev += fe.push(buf_a[:k], buf_w[:k])
            else:
                ev += fe.push(acc[i:i + step], gyr[i:i + step])
            i += step
            if fe.remounts_s and chunk not in found_at:
                found_at[chunk] = t[min(i, t.size) - 1]     # when P reported the move
        ev += fe.flush()
        return fe, np.array([e.time_s for e in ev]), np.array([e.speed_mps for e in ev])

    fe0, tc, v0 = speeds(imu.accel_b, imu.gyro_b)
    fe, tc1, v = speeds(a, w)
    speeds(a, w, chunk=333)
    t_found_c = found_at[333]
    # the remount is placed after the last block that agreed with the old attitude
    assert fe0.remounts_s == [] and len(fe.remounts_s) == 1 and t_r - 6.0 <= fe.remounts_s[0] <= t_r
    # and the dead reckoning begins again after the move, at the end of the first block that
    # showed the new attitude (a warm-up that took in the old one mixed two gravities: its
    # yaw came out 74 deg off, and its speed was 4 m/s where the car drove 12)
    assert t_r <= fe.settled_s[0] <= t_found_c
    np.testing.assert_array_equal(tc1, tc)
    # the new warm-up (20 s) and the filter's settling, and the windows made after P reported
    # the move (pushed in chunks, those before used the old mounting: see SpeedTrack)
    late = (tc > fe.remounts_s[0] + 30.0) & (tc > t_found_c + 1.0)
    assert late.sum() >= 5
    # a dead reckoning started again mid-drive (from 0 m/s, sd 15) is not the unmoved one
    # to the digit: its speeds here are a median 1.0 m/s off (2.5 m/s when it began again
    # where the move may have begun, with P's gravity norm the median of all blocks' norms;
    # 2.2 m/s before commit e692f3f, whose sign test on gentle turns signs the new mounting at
    # the end of its 20 s warm-up, from fewer samples, instead of waiting for a firm turn)
    assert np.median(np.abs(v[late] - v0[late])) < 2.0
    fe_c, _, v_c = speeds(a, w, chunk=333)
    assert fe_c.remounts_s == fe.remounts_s and fe_c.settled_s == fe.settled_s
    np.testing.assert_allclose(v_c[late], v[late], atol=1e-6)
    _, _, v_r = speeds(a, w, chunk=333, reuse=True)     # the raw samples kept for the restart are copies
    np.testing.assert_allclose(v_r, v_c, atol=1e-9)
    # a move found before the first warm-up is over: the stretch before it gets a mounting
    # of its own samples only, so chunks give the same speeds there too
    fe_w, _, v_w = speeds(a, w, warmup_s=60.0)
    for chunk in (1000, 250):
        fe_wc, _, v_wc = speeds(a, w, chunk=chunk, warmup_s=60.0)
        assert fe_wc.remounts_s == fe_w.remounts_s
        np.testing.assert_allclose(v_wc, v_w, atol=1e-6)
    # without the restart, gravity leaks into the forward axis from the move on
    from fusion.frontend import SpeedTrack

    monkeypatch.setattr(SpeedTrack, "_remount", lambda self, r_s, i_r, i_settled, i_next: None)
    _, _, v_kept = speeds(a, w)
    assert np.median(np.abs(v_kept[late] - v0[late])) > 5.0
