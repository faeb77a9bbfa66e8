"""Tuning the filters on held-out drives (fusion.tuning): the stages, their tables, the tie
rule, and the one-line summary."""
import numpy as np
import pytest

from fusion import RoutePositioner


def test_tune_does_not_run_a_cell_size_that_makes_the_same_grid(trained, monkeypatch):
    # 10.5 m cells make the tiny route's grid of 10 m cells (10 per 100 m segment): the cell
    # stage copies the configured size's error and runs nothing; a size that cannot make a grid
    # (here below JointFilterConfig's 0.1 m; on a long route, too many states) is not tried at all
    c, pos = trained
    p = RoutePositioner(c.route, pos.segmentor, config=pos.config)
    p.class_prior_ = pos.class_prior_
    held = c.split("val") + c.split("test")
    assert len(held) >= 3 and pos.config.joint.cell_m == 10.0
    runs = []
    real = p._run
    monkeypatch.setattr(p, "_run", lambda *a, **k: runs.append(1) or real(*a, **k))
    none = dict(control_sds=(), profile_rates=(), vibration_gains=(), still_speeds=(), relocate_probs=(),
                emission_floors=(), level_per_readings=())
    table = p.tune([c.recording(d) for d in held], [c.truth(d) for d in held], powers=(1.0,),
                   speed_floors=(1.0,), cell_sizes=(10.5, 1e-3), **none)
    assert len(runs) == len(held)                       # the power x floor table only
    cells = dict((k, v) for k, v in p.tuning_["cell_m_mean_error_m"])
    assert cells == {10.0: table[(1.0, 1.0)], 10.5: table[(1.0, 1.0)]}
    assert p.config.joint.cell_m == 10.0


def test_tuning_line_reads_new_and_old_tuning_tables():
    from fusion.tuning import tuning_line

    new = {"emission_power": 0.35, "speed_sd_floor": 1.0, "cell_m": 5.0, "profile_rate_per_s": 0.02,
           "vibration_gain": 3.0, "still_speed_mps": 3.0, "relocate_prob": 1e-7, "emission_floor": 0.2,
           "relocate_prob_mean_error_m": [[1e-7, 7.0]], "emission_floor_mean_error_m": [[0.2, 6.5], [0.05, 6.9]]}
    line = tuning_line(new)
    assert "emission floor 0.2" in line and line.endswith("mean error 6.5 m with all of them")
    old = {k: v for k, v in new.items() if not k.startswith("emission_floor")}
    line = tuning_line(old)          # tuned before the emission floor was: the relocation's table
    assert "emission floor -" in line and line.endswith("mean error 7.0 m with all of them")
    assert "emission power -" in tuning_line({}) and "mean error" not in tuning_line({})
    assert "level -," in line
    with_control = {**new, "control_sd_mps2": 0.15}
    assert "level once per reading," in tuning_line({**with_control, "level_per_reading": True})
    assert "level every window," in tuning_line({**with_control, "level_per_reading": False})
    # no control: the switch does nothing, and says so
    assert "level -," in tuning_line({**new, "control_sd_mps2": 0.0, "level_per_reading": True})


def test_tune_emission_power_on_held_out_drives(trained, tmp_path):
    from dataclasses import replace

    from fusion.metrics import distance_errors

    c, pos = trained
    p = RoutePositioner(c.route, pos.segmentor, config=pos.config)
    p.class_prior_ = pos.class_prior_
    held = c.split("test")
    table = p.tune([c.recording(d) for d in held], [c.truth(d) for d in held], powers=(0.3, 1.0),
                   speed_floors=(1.0, 10.0))
    assert set(table) == {(0.3, 1.0), (0.3, 10.0), (1.0, 1.0), (1.0, 10.0)}
    best = (p.config.hmm.emission_power, p.config.joint.speed_sd_floor)
    assert table[best] <= 1.03 * min(table.values()) and p.tuning_["emission_power"] == best[0]
    better_tied = [k for k, v in table.items() if v <= 1.03 * min(table.values()) and (k[0], -k[1]) > (best[0], -best[1])]
    assert not better_tied
    assert p.tuning_["speed_sd_floor"] == best[1]
    # the last stage's table is the mean error locate() gives with everything chosen (the
    # power's table is that error while the later fields were still the configured ones)
    errs = []
    for d in held:
        tk = p.locate(c.recording(d))
        errs.append(distance_errors(c.route, tk.s_m, np.interp(tk.time_s, c.truth(d).time_s, c.truth(d).s_m)))
    last = dict((k, v) for k, v in p.tuning_["emission_floor_mean_error_m"])
    assert np.mean(np.concatenate(errs)) == pytest.approx(last[p.tuning_["emission_floor"]], rel=1e-9)
    assert p.tuning_["emission_floor"] == p.config.hmm.emission_floor in last
    assert set(last) == ({0.05, 0.2} if len(held) >= 3 else {pos.config.hmm.emission_floor})
    # the standstill speed is one of the fields tried (all three values where there are three
    # held-out drives or more, else only the configured one)
    stills = dict((k, v) for k, v in p.tuning_["still_speed_mean_error_m"])
    assert set(stills) == ({0.0, 1.5, 3.0} if len(held) >= 3 else {pos.config.joint.still_speed_mps})
    assert p.tuning_["still_speed_mps"] == p.config.joint.still_speed_mps in stills
    # the speed control is tried first after the power and the floor: its configured value's
    # error is the power's table's; then the cell size, whose configured value's error is
    # the control's chosen one's, and the size chosen is the one the config holds
    ctrls = dict((k, v) for k, v in p.tuning_["control_sd_mean_error_m"])
    assert ctrls[pos.config.joint.control_sd_mps2] == pytest.approx(table[best], rel=1e-12)
    assert set(ctrls) == ({0.0, 0.15, 0.4} if len(held) >= 3 else {pos.config.joint.control_sd_mps2})
    assert p.tuning_["control_sd_mps2"] == p.config.joint.control_sd_mps2 in ctrls
    cells = dict((k, v) for k, v in p.tuning_["cell_m_mean_error_m"])
    assert cells[pos.config.joint.cell_m] == pytest.approx(ctrls[p.tuning_["control_sd_mps2"]], rel=1e-12)
    assert set(cells) == ({10.0, 5.0} if len(held) >= 3 else {pos.config.joint.cell_m})
    assert p.tuning_["cell_m"] == p.config.joint.cell_m in cells
    first = dict((k, v) for k, v in p.tuning_["profile_rate_mean_error_m"])
    assert first[pos.config.joint.profile_rate_per_s] == pytest.approx(cells[p.tuning_["cell_m"]], rel=1e-12)
    p.save(tmp_path / "m")
    back = RoutePositioner.load(tmp_path / "m")
    assert back.config.hmm.emission_power == best[0] and back.tuning_["emission_power"] == best[0]
    assert back.config.joint.speed_sd_floor == best[1]
    with pytest.raises(RuntimeError, match="needs a trained"):
        RoutePositioner(c.route, pos.segmentor, config=replace(pos.config)).tune([c.recording(held[0])])
    with pytest.raises(ValueError, match="held-out recordings"):
        p.tune([])
    # a trial that fails leaves the configuration as it was (here the second of them)
    before = p.config
    calls = []
    real_run = p._run

    def failing_run(*a, **k):
        calls.append(1)
        if len(calls) > len(held):
            raise RuntimeError("a trial failed")
        return real_run(*a, **k)

    p._run = failing_run
    with pytest.raises(RuntimeError, match="a trial failed"):
        p.tune([c.recording(d) for d in held], [c.truth(d) for d in held], powers=(0.5, 0.7), speed_floors=(3.0,))
    del p._run
    assert p.config is before and len(calls) == len(held) + 1
