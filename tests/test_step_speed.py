"""The window speeds the filters step by: the mean over each step, and the dead reckoning's
change of speed as the joint filter's control input (fusion.frontend, fusion.fuser)."""
import numpy as np


def test_the_window_speed_is_the_speed_over_the_filters_step(trained):
    # each window's dead-reckoned speed is the mean over the step the filters take, from the
    # last window's centre to its own, so that speed x step is the distance between the two
    # centres; the window's own mean (the speed at its centre) ran a second ahead of it: in
    # braking it makes too little distance, in accelerating too much (measured on the tiny
    # campaign's test drives, mean error of a step's distance, braking / accelerating by more than
    # 2 m/s per step: the truth's own window means -3.8 / +2.3 m, the front end's step speeds +0.7 /
    # -0.1 m, its window means before -3.1 / +2.1 m)
    from fusion.frontend import window_means

    c, pos = trained
    step_err, own_err, dv_true = [], [], []
    for d in c.split("test"):
        truth = c.truth(d)
        rec = c.recording(d)
        t, proba, v, vsd, env = pos._inputs(rec)
        s = np.interp(t, truth.time_s, truth.s_m)
        tt = np.arange(truth.time_s[0], truth.time_s[-1], 0.01)
        v_true = np.interp(tt, truth.time_s, truth.speed_mps)
        half = 0.5 * pos.config.preprocess.window_s
        own = window_means(tt, v_true, t - half, t + half)        # the window's own mean, truth
        ok = vsd[1:] < 10.0
        dt = np.diff(t)
        step_err.append((v[1:] / pos.speed_scale_ * dt - np.diff(s))[ok])
        own_err.append((own[1:] * dt - np.diff(s))[ok])
        dv_true.append(np.diff(own)[ok])
    e, o, a = map(np.concatenate, (step_err, own_err, dv_true))
    brake, go = a < -2.0, a > 2.0
    assert brake.sum() >= 10 and go.sum() >= 10
    # the truth's own window means are a metre or more off in braking and accelerating
    assert np.mean(o[brake]) < -1.0 and np.mean(o[go]) > 1.0
    # the front end's step speeds, with the dead reckoning's errors, are not
    for m in (brake, go):
        assert abs(np.mean(e[m])) < 0.5 * abs(np.mean(o[m]))


def _first_test_drive(c, pos):
    """The first test drive's filter inputs, its true distance at the windows and the true mean
    speed over each step (NaN for the first)."""
    d = c.split("test")[0]
    inputs = pos._inputs(c.recording(d))
    truth = c.truth(d)
    s_true = np.interp(inputs[0], truth.time_s, truth.s_m)
    return inputs, s_true, np.r_[np.nan, np.diff(s_true) / np.diff(inputs[0])]


def test_a_dead_reckoning_begun_again_does_not_drive_the_filters_speed(trained):
    # after a remount or a sign put right the dead reckoning begins again from 0 m/s with an
    # sd of 15 m/s, and jumps to its speed at the first turn or stop: that change is a
    # correction, not motion, and must not stop the joint filter (no control across the
    # restart, whose variance jumps: fusion.fuser.CONTROL_RESTART_SD_MPS; the correction after it
    # widens the control's walk by the variance it removed)
    c, pos = trained
    (t, proba, v, vsd, env), s_true, vt = _first_test_drive(c, pos)
    k = int(np.flatnonzero(vt > 8.0)[5])         # a window while cruising
    v2, sd2 = v.copy(), vsd.copy()
    v2[k:k + 5], sd2[k:k + 5] = 0.3, 15.0         # begun again: 0 m/s, sd 15, then its speed
    tk = pos._run(t, proba, v2, sd2, env)
    ref = pos._run(t, proba, v, vsd, env)
    # the filter's speed holds through the stretch (the profile and the evidence keep it),
    # and its position stays within 25 m of the undisturbed run's
    assert np.min(tk.speed_mps[k:k + 6]) > 0.5 * np.min(vt[k:k + 6])
    assert np.max(np.abs(tk.s_m[k:k + 12] - ref.s_m[k:k + 12])) < 25.0


def test_a_speed_the_front_end_does_not_know_is_no_evidence(trained):
    # where the dead reckoning does not know the speed (no mounting sign yet, or no reading
    # has set its level: strapdown.speed_filter.SpeedFilter.LEVEL_KNOWN_BELOW_SD) the front
    # end says so (its guess, 0 m/s, with an sd of UNKNOWN_SPEED_SD), and the joint filter
    # hears nothing of the speed there: the speed profile and the segmentor carry it. Taken as
    # a reading with its own sd, as the dead reckonings reported a speed whose level no reading
    # had set (its guess of 0 m/s held at zero, sd 15 and growing), it leans the filter
    # towards standing still, window after window (measured here: the filter's speed over 40
    # windows of cruising -0.2 m/s off the truth with the speed unknown, -1.1 m/s with the
    # guess; its position 18 against 29 m off)
    from strapdown.speed_filter import UNKNOWN_SPEED_SD

    c, pos = trained
    (t, proba, v, vsd, env), s_true, vt = _first_test_drive(c, pos)
    k = int(np.flatnonzero(vt > 8.0)[3])
    n = 40
    unknown_v, unknown_sd = v.copy(), vsd.copy()
    unknown_v[k:k + n], unknown_sd[k:k + n] = 0.0, UNKNOWN_SPEED_SD
    guess_sd = unknown_sd.copy()
    guess_sd[k:k + n] = 15.0
    unk = pos._run(t, proba, unknown_v, unknown_sd, env)
    # the guess heard at every window, as it was (heard once per reading,
    # JointFilterConfig.level_per_reading, its lean is -0.33 m/s instead of -1.1)
    from dataclasses import replace

    config = pos.config
    pos.config = replace(config, joint=replace(config.joint, level_per_reading=False))
    try:
        guess = pos._run(t, proba, unknown_v, guess_sd, env)
    finally:
        pos.config = config
    # whatever the unknown speed reads, the joint filter's track is the same: no speed
    # likelihood, no control, and the road-profile match laid out by the filter's own speed
    # (with the guess, a reading of 0 against one of 25 m/s moved it by up to 310 m)
    assert pos.vibration_map_ is not None and pos.config.joint.vibration_gain > 0
    other_v = unknown_v.copy()
    other_v[k:k + n] = 25.0
    other = pos._run(t, proba, other_v, unknown_sd, env)
    np.testing.assert_allclose(other.s_m, unk.s_m, rtol=0, atol=1e-9)
    np.testing.assert_allclose(other.speed_mps, unk.speed_mps, rtol=0, atol=1e-9)
    span = slice(k, k + n)
    moving = vt[span] > 3.0
    assert moving.mean() > 0.7
    lean_unk = np.mean((unk.speed_mps[span] - vt[span])[moving])
    lean_guess = np.mean((guess.speed_mps[span] - vt[span])[moving])
    assert abs(lean_unk) < 0.6 and lean_guess < lean_unk - 0.5
    err_unk = np.mean(np.abs(unk.s_m[span] - s_true[span]))
    err_guess = np.mean(np.abs(guess.s_m[span] - s_true[span]))
    assert err_unk < 0.8 * err_guess


def test_the_windows_since_the_dead_reckonings_last_reading_are_counted():
    from fusion.fuser import windows_since_reading

    # its sd grows between readings; a fall is a reading; an unknown speed, and a dead
    # reckoning begun again (sd 15 m/s), start again
    sds = [0.5, 0.6, 0.7, 0.7, 0.3, 0.35, None, 2.0, 2.1, 15.0, 15.1, 1.0]
    counts, k, prev = [], 0, None
    for s in sds:
        k = windows_since_reading(k, prev, s)
        counts.append(k)
        prev = s
    assert counts == [1, 2, 3, 4, 1, 2, 1, 1, 2, 1, 2, 1]


def test_a_drift_between_readings_is_heard_once_not_at_every_window(trained):
    # a drift the dead reckoning has not learned (a grade's g sin(grade)) is one error of its
    # level until the next reading, the same in every window: heard at every window as news,
    # it made the filter sure of a wrong speed and its position band missed the truth
    # (JointFilterConfig.level_per_reading). Here 20 windows of cruising whose dead-reckoned
    # speed drifts to 3 m/s too fast, its sd growing as the dead reckoning's does with no reading
    from dataclasses import replace

    c, pos = trained
    (t, proba, v, vsd, env), s_true, vt = _first_test_drive(c, pos)
    k = int(np.flatnonzero(vt > 8.0)[2])
    n = 20
    assert k + n <= t.size
    v2, sd2 = v.copy(), vsd.copy()
    v2[k:k + n] += np.linspace(0.1, 3.0, n) * pos.speed_scale_
    sd2[k:k + n] = np.maximum(sd2[k:k + n], np.linspace(1.0, 3.0, n) * pos.speed_scale_)
    assert pos.config.joint.level_per_reading and pos.config.joint.control_sd_mps2 > 0
    config = pos.config
    runs = {}
    try:
        for once in (True, False):
            pos.config = replace(config, joint=replace(config.joint, level_per_reading=once))
            runs[once] = pos._run(t, proba, v2, sd2, env)
    finally:
        pos.config = config
    sl = slice(k + 8, k + n)
    err = {o: np.abs(tk.s_mean_m[sl] - s_true[sl]) for o, tk in runs.items()}
    dv = {o: np.mean(np.abs(tk.speed_mps[sl] - vt[sl])) for o, tk in runs.items()}
    # heard once, the filter's speed follows the drift less (measured: 0.70 against 1.59 m/s
    # off the truth over the last 12 windows, where the drift is 1.3-3.0 m/s), and its
    # position stays nearer the truth (4.5 against 8.8 m), inside its band
    assert dv[True] < 0.6 * dv[False]
    assert np.mean(err[True]) < 0.7 * np.mean(err[False])
    assert np.all(err[True] <= 2.0 * runs[True].s_sd_m[sl])
