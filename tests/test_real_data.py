"""The inertial half of the library on real phyphox car recordings (skipped without them)."""
import numpy as np

from fusion.benchmark import real_dr

from .conftest import require_gyor


def test_dead_reckoning_on_real_recordings_against_their_gnss():
    rows = real_dr.run(require_gyor())
    assert len(rows) == 5 and not [r for r in rows if "skipped" in r]
    for r in rows:
        name = r["recording"]
        # most of them start while driving; the phone lies in each car its own way
        assert abs(r["along_final_error_pct"]) < 35.0, name
        assert r["along_mean_abs_error_m"] < 0.2 * r["distance_m"], name
        # (measured 3.55 / 1.15 / 5.25 / 1.79 / 2.18 m/s with the 0.5 Hz turn-speed low-pass,
        # whose distances are better: the speed errors there cancel over a drive)
        assert r["speed_rms_error_mps"] < 5.5, name
        assert abs(r["dr_speed_median_mps"] - r["gnss_speed_median_mps"]) < 0.3 * r["gnss_speed_median_mps"], name
        # along the known route, dead reckoning beats the paper's 2-D dead reckoning
        assert r["along_mean_abs_error_m"] < r["level_dr_mean_m"], name
    assert np.median([abs(r["along_final_error_pct"]) for r in rows]) < 15.0


def test_stationary_detection_holds_at_every_rate_on_real_recordings():
    # the check: against GNSS speed < 0.3 m/s, at the native rate, resampled to 50,
    # 25 and 10 Hz, and smoothed at 2 and 1 Hz (a 10 Hz logger's pre-filtered output, where
    # the fixed thresholds called a moving car stationary for up to 48 % of its moving time)
    res = real_dr.run_variants(require_gyor())
    wheelbase = res.pop("_wheelbase")
    assert set(res) == {v[0] for v in real_dr.VARIANTS + real_dr.ECHO_VARIANTS + real_dr.FRONT_END_VARIANTS}
    # each export shows its car's wheelbase (2.24-2.35 m measured: one car)
    assert all(2.0 < w < 3.2 for w in wheelbase["own"].values()) and len(wheelbase["prior"]) == 5
    front = {v[0] for v in real_dr.FRONT_END_VARIANTS}
    smooth = "10 Hz, 1 Hz low-pass, front end"
    for label in front - {smooth}:
        # the speed locate runs: no stops reported, its speed and sigma on every export. Three
        # exports hold their distance (measured 0.94-1.06 at the native rate and at 10 Hz);
        # rsq_q2-01 (no turn shows the sign for 100 s) and the 108 s rsq_q3-01 (its first 70 s
        # give a yaw 19 deg off, and a forward bias of -0.2 m/s² that no reading sees for 65 s)
        # do not (0.84 and 0.55): the known weakness
        by = {r["recording"]: r for r in res[label]}
        assert len(by) == 5 and all(np.isnan(r["stationary_agreement"]) and np.isfinite(r["speed_z_rms"])
                                    for r in by.values()), label
        for name in ("rsq_q1-00", "rsq_q2-00", "test-00"):
            assert 0.85 < by[name]["distance_ratio"] < 1.15, (name, label)
        assert 0.7 < by["rsq_q2-01"]["distance_ratio"] < 1.15 and 0.48 < by["rsq_q3-01"]["distance_ratio"] < 1.15, label
    # smooth 10 Hz input: a quiet stretch of cruise at an unknown speed is no stop. It was
    # taken for one on rsq_q3-01 (at 9.7 m/s) and rsq_q2-00 (at 4 m/s): RMS(error / sigma)
    # 48.8 and 36.1, the speed near zero with a small sigma; measured 0.45 and 0.21 since. The
    # 108 s rsq_q3-01 has no stop and no turn firm enough for a speed reading: its distance is
    # lost (0.16), but the front end says it does not know the speed (an sd of
    # UNKNOWN_SPEED_SD on every sample: no reading ever set its level, so no z either)
    by = {r["recording"]: r for r in res[smooth]}
    assert len(by) == 5 and all(r["speed_z_rms"] < 2.5 for n, r in by.items() if n != "rsq_q3-01"), by
    assert by["rsq_q3-01"]["speed_unknown_share"] > 0.99 and np.isnan(by["rsq_q3-01"]["speed_z_rms"])
    for name in ("rsq_q1-00", "rsq_q2-00", "test-00"):
        assert 0.85 < by[name]["distance_ratio"] < 1.15, name
    for label, rows in ((k, v) for k, v in res.items() if k not in front):
        assert len(rows) == 5, label
        for r in rows:
            where = f"{r['recording']} at {label}"
            assert r["stationary_agreement"] >= 0.95, where
            assert r["moving_called_stationary"] < 0.02, where
            # the collapse that the fixed thresholds caused (0.56 of the distance at 10 Hz)
            assert 0.8 < r["distance_ratio"] < 1.35, where
    # with the axle echo (the wheelbase from the other four exports) the distance holds
    # within 7 % of GNSS on four exports (measured 0.98-1.03; without it 0.90-1.08; 0.97-1.04
    # when a sd of 5 m/s counted as an unknown speed). On rsq_q1-00 the batch filter's first
    # echo readings, at an unknown speed, lock onto a peak at 0.55-0.6 of the speed for 30 s
    # (strapdown.axle_echo.BROAD_SD_MPS's note); the state then falls below zero, and the
    # turn at 36 s teaches the bias that drift too (SpeedFilter.step keeps a state below zero
    # where the level is known): 1.12, its speed RMS error 4.5 m/s (1.06 and 2.9 m/s while
    # the state was clamped at zero). The front end's echo row, what locate runs, holds it
    # below (1.06, 2.0 m/s)
    for label in ("native, axle echo", "50 Hz, axle echo"):
        assert all(abs(r["distance_ratio"] - 1) < (0.15 if r["recording"] == "rsq_q1-00" else 0.07)
                   for r in res[label]), label
    # and so does the front end's speed with it, on every export, rsq_q2-01 and rsq_q3-01
    # included (measured 0.98-1.07 of the distance, speed RMS error 1.1-2.4 m/s against GNSS,
    # RMS(error / sigma) 0.6-1.7; without the echo 0.44-1.05 and up to 6.2 m/s)
    by = {r["recording"]: r for r in res["native, front end, axle echo"]}
    assert len(by) == 5 and all(abs(r["distance_ratio"] - 1) < 0.1 and r["speed_rms_error_mps"] < 3.0
                                and r["speed_z_rms"] < 2.0 for r in by.values()), by


def test_a_quiet_second_at_speed_is_not_a_stop_on_real_recordings():
    # rsq_q1-00 resampled to 25 and 10 Hz: a quiet second at 4.5 m/s (speed sigma 1.1 m/s)
    # passed the 4-sigma gate as a stop, the speed went to zero with a 2 cm/s sigma, and
    # RMS(speed error / sigma) while moving was 12.5; with the 3-sigma gate it is 1.4
    path = require_gyor() / "rsq_q1-00"
    for rate in (25.0, 10.0):
        r = real_dr.evaluate_recording(path, rate_hz=rate)
        assert r["moving_called_stationary"] == 0.0, rate
        assert r["speed_z_rms"] < 2.0, rate


def test_a_real_car_is_not_taken_for_a_vehicle_that_leans_into_its_turns():
    # strapdown.lean corrects the turn speed of a two-wheeler that leans into its turns; a
    # car body rolls a little out of them, and its lateral force as read already follows the
    # yaw rate (cosine 0.91-0.98 on these exports, the level one within 0.03 of it)
    import strapdown as sd
    from fusion.io.phyphox import read_phyphox
    from strapdown.lean import LeanCompensator

    for path in sorted(p for p in require_gyor().iterdir() if p.is_dir()):
        rec = read_phyphox(path)
        imu = rec.aligned(rec.accel_rate_hz)
        m = sd.estimate_mounting_yaw(imu.time_s, imu.accel_b, imu.gyro_b)
        lc = LeanCompensator(rec.accel_rate_hz, float(np.linalg.norm(m.gravity_b)))
        a_lat = (imu.accel_b @ m.mat_vb.T)[:, 1]
        np.testing.assert_array_equal(lc.push(a_lat, imu.gyro_b @ m.mat_vb.T), a_lat, err_msg=path.name)
        # nor with the front end's mounting (the first minute's levelling and its refinements),
        # whose levelling error turned yaw into roll for a rule that read the roll's sign
        import fusion.frontend as fe

        track = fe.SpeedTrack(rec.accel_rate_hz, t0_s=float(imu.time_s[0]))
        track.push(imu.accel_b, imu.gyro_b)
        track.flush()
        assert track._dr.lean.n_leaning == 0, path.name
