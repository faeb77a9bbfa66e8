"""Choosing a positioner's filter settings on held-out drives of its route:
:meth:`fusion.RoutePositioner.tune` (:func:`tune`), and the settings it tries.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from tqdm.auto import tqdm

from .estimators.joint import JointGrid
from .metrics import distance_errors

__all__ = ["tune", "tuning_line", "EMISSION_POWERS", "SPEED_FLOORS", "CONTROL_SDS", "LEVEL_PER_READING", "CELL_SIZES", "PROFILE_RATES",
           "VIBRATION_GAINS", "STILL_SPEEDS", "RELOCATE_PROBS", "EMISSION_FLOORS"]

#: emission powers and dead-reckoning speed floors (m/s) :func:`tune` tries (0.05 and 0.1
#: since the turn-speed low-pass: with better speeds and the road-profile match, the car's
#: validation drives chose 0.15, then the grid's lowest; with them they still choose it,
#: 11 m against 12-13 m at 0.05 and 0.1, ``bash scripts/main.sh``)
EMISSION_POWERS = (0.05, 0.1, 0.15, 0.25, 0.35, 0.5, 0.7, 1.0)
SPEED_FLOORS = (0.0, 0.5, 1.0, 3.0, 10.0, 30.0)
TIE_REL = 0.03
#: cores of the joint filter's speed walk under the dead reckoning's change of speed
#: (``JointFilterConfig.control_sd_mps2``, m/s²; 0: no control, the plain walk) :func:`tune`
#: tries once power and floor are chosen: how good a dead reckoning's changes are depends on
#: the vehicle and the phone. Cached inputs (session 24, the tuned settings otherwise, mean
#: error on the validation and test drives): the simulated car 5.53 m without the control
#: and step speeds, 3.93 m with both; the scooter, whose dead-reckoned changes are five times
#: worse (their residual against the truth 0.27 m/s per 2 s in median absolute x 1.48, the
#: car's 0.04-0.08 m/s), 16.9 m without the control and 18.8 m with it
CONTROL_SDS = (0.0, 0.15, 0.4)
#: the dead reckoning's level heard once per reading, or at every window
#: (``JointFilterConfig.level_per_reading``), tried where the control is on: the simulated
#: ``car`` (10 test drives) and unseen vehicles gain by it, 9.7 -> 8.8 and 15.8 -> 15.3 m, but
#: ``car-quick`` (4 test drives, a dead reckoning of 12 m mean error along the route) loses,
#: 4.6 -> 4.9 m (session 28), so the held-out drives choose
LEVEL_PER_READING = (True, False)
#: largest position cells (m) :func:`tune` tries once power and floor are chosen. A grid
#: filter's shift splits each speed bin's mass between the two nearest cells, which adds
#: up to cell² / 4 of variance per window that the motion model does not have (numerical
#: diffusion); on the simulated car, 10 m cells widened the belief beyond its error (the
#: saved model of ``bash scripts/main.sh``, commit 00de473: validation drives' mean error
#: 6.44 m at 10 m cells and 5.82 m at 5 m; the ±2σ band covered 99.7 % and 99.4 %, the test
#: drives' 98.5 % and 97.6 %), while the scooter, whose dead-reckoned distance is off by a
#: scale its model lacks, needed that spread (17.2 m and 18.1 m). Finer cells cost time:
#: the car's filter step 0.34-0.51 ms with 10 m cells and 0.60-0.62 ms with 5 m in three
#: timings (``fusion.benchmark.filter_speed``), so the route's validation drives choose
CELL_SIZES = (10.0, 5.0)
#: pulls towards the speed profile (1/s) :func:`tune` tries once the cells are chosen
PROFILE_RATES = (0.0, 0.02, 0.05, 0.1)
#: weights of the road-profile match :func:`tune` tries after the pull
VIBRATION_GAINS = (0.0, 0.3, 1.0, 3.0, 10.0)
#: speeds below which the segmentor is heard only in part (m/s; 0: at every speed)
#: :func:`tune` tries before the relocation: on the simulated car-quick the rule saved a
#: drive lost at a long stop (ours 46.5 -> 10.7 m), on the scooter it cost (a saved
#: model's test drives: 25.8 m at 0, 27.2 m at 1.5, 29.4 m at 3), so the route's
#: validation drives choose
STILL_SPEEDS = (0.0, 1.5, 3.0)
#: chances per window of a jump anywhere :func:`tune` tries after the standstill
RELOCATE_PROBS = (1e-5, 1e-6, 1e-7)
#: the segmentor's emission floors (:class:`fusion.estimators.hmm.HMMConfig`) :func:`tune`
#: tries last: the default, 0.2, is for a model that cannot be tuned (one training drive);
#: with held-out drives the power is tuned first, and a floor that tempers less may then be
#: better
EMISSION_FLOORS = (0.05, 0.2)
#: fewer held-out drives than this keep the configured rate (too few to choose it)
PROFILE_MIN_DRIVES = 3


def tune(pos, recordings, truths=None, *, powers=None, speed_floors=None, control_sds=None, cell_sizes=None,
         profile_rates=None, vibration_gains=None, still_speeds=None, relocate_probs=None,
         emission_floors=None, level_per_readings=None, progress: bool = False) -> dict:
    """Choose the filter settings of a trained positioner ``pos`` on held-out drives of the
    route (not the training drives), by the mean 2-D error of the fused estimate; each
    stage with the settings chosen so far:

    - Emission power: consecutive 2 s windows of a road stretch look alike, so their
      classification errors are correlated; the HMM, which multiplies their likelihoods
      as if they were independent, grows overconfident in a wrong segment. A power below
      1 counts them as fewer independent observations. The segmentor's calibration on
      single windows cannot fix this (it is about sequences), so the power is learned
      from whole held-out drives.
    - Speed floor (``JointFilterConfig.speed_sd_floor``): the uncertainty added to the
      dead-reckoned speed. Where it is biased (a scooter leans into turns, so the
      non-holonomic speed ``a_lat / yaw_rate`` reads low), a larger floor lets the
      segment sequence carry the speed instead.
    - Speed control (``JointFilterConfig.control_sd_mps2``): tried next, on three held-out
      drives or more (:data:`CONTROL_SDS`): how far the dead reckoning's change of speed
      from one window to the next is trusted (0: not used).
    - Level per reading (``JointFilterConfig.level_per_reading``): next, where the control
      is on, on three held-out drives or more (:data:`LEVEL_PER_READING`).
    - Cell size (``JointFilterConfig.cell_m``): tried once the power and the floor are
      chosen, on three held-out drives or more (:data:`CELL_SIZES`); the configured
      size stays unless another lowers the error by more than the tie margin, and a size
      that gives the same grid (segments already finer) is not run again.
    - Profile pull (``JointFilterConfig.profile_rate_per_s``): tried next, on three
      held-out drives or more.

    - Road-profile match (``JointFilterConfig.vibration_gain``): tried next, on three
      held-out drives or more, when the model has a vibration map.
    - Standstill (``JointFilterConfig.still_speed_mps``): next, on three held-out drives
      or more.
    - Relocation (``JointFilterConfig.relocate_prob``): next, on three held-out drives or
      more.
    - Emission floor (``HMMConfig.emission_floor``): tried last, on three held-out drives or
      more (:data:`EMISSION_FLOORS`).

    Returns {(power, speed floor): mean error m} and sets all ten in ``pos.config``; ``pos.tuning_``
    keeps the tables. Settings within 3 % of the best error count as tied; of those, the
    one nearest the untuned filter wins.
    """
    from .positioner import _as_recording

    if not hasattr(pos, "class_prior_"):
        raise RuntimeError("tune() needs a trained RoutePositioner: call fit() first")
    if level_per_readings is not None and not all(isinstance(v, bool) for v in level_per_readings):
        raise ValueError(f"level_per_readings must hold True or False (got {list(level_per_readings)!r})")
    truths = [None] * len(recordings) if truths is None else list(truths)
    if not recordings or len(truths) != len(recordings):
        raise ValueError(f"tune() needs held-out recordings (got {len(recordings)} and {len(truths)} truths)")
    cases = []
    for rec, tr in tqdm(list(zip(recordings, truths)), desc="tuning", disable=not progress):
        rec = _as_recording(rec)
        inputs = pos._inputs(rec)
        pre_t = inputs[0]
        if tr is not None:
            s_true, on = np.interp(pre_t, tr.time_s, tr.s_m), np.ones(pre_t.size, bool)
        else:  # GNSS as the reference: only the windows on the route count
            s_true, on = pos.route.distance_along(rec, pre_t), pos._on_route(rec, pre_t)
        cases.append((inputs, s_true, on))
    base = pos.config

    def mean_error(config) -> float:
        """The mean error of ``config`` on the held-out cases; a failed trial leaves the
        positioner as it was."""
        pos.config = config
        try:
            errs = [distance_errors(pos.route, pos._run(*inp).s_m, s_true)[on] for inp, s_true, on in cases]
        except BaseException:
            pos.config = base
            raise
        return float(np.mean(np.concatenate(errs)))

    table = {}
    for pw in powers or EMISSION_POWERS:
        for fl in speed_floors or SPEED_FLOORS:
            table[(float(pw), float(fl))] = mean_error(
                replace(base, hmm=replace(base.hmm, emission_power=float(pw)),
                        joint=replace(base.joint, speed_sd_floor=float(fl))))
    # a few held-out drives rank near-equal settings by chance: among those within
    # tie_rel of the best, keep the one closest to the untuned filter (the largest
    # power, then the smallest floor)
    lowest = min(table.values())
    near = [k for k, v in table.items() if v <= lowest * (1.0 + TIE_REL)]
    best = max(near, key=lambda k: (k[0], -k[1]))
    pos.config = replace(base, hmm=replace(base.hmm, emission_power=best[0]),
                          joint=replace(base.joint, speed_sd_floor=best[1]))
    def one_field(name, values, enabled, current_error, key=float, part="joint", cast=float):
        """Try ``values`` of one JointFilterConfig field (with ``part='hmm'``, of HMMConfig) with
        the rest as chosen so far; the configured value stays unless another lowers the error by more than the tie
        margin. ``key(value)`` names the filter a value makes: values of one key are run
        once (cell sizes that make the same grid), a key of None is not run (a grid that
        cannot be made); ``cast`` makes a value of the field (``bool`` for a switch). Returns
        (chosen value, {value: mean error m})."""
        def with_value(config, v):
            return replace(config, **{part: replace(getattr(config, part), **{name: v})})

        default = cast(getattr(getattr(base, part), name))
        errs = {default: current_error}
        if enabled and len(cases) >= PROFILE_MIN_DRIVES:
            chosen = pos.config
            run = {key(default): current_error}
            for v in map(cast, values):
                k = key(v)
                if v in errs or k is None:
                    continue
                if k not in run:
                    run[k] = mean_error(with_value(chosen, v))
                errs[v] = run[k]
            pos.config = chosen
        pick = min(errs, key=errs.get)
        if errs[pick] > errs[default] * (1.0 - TIE_REL):
            pick = default
        pos.config = with_value(pos.config, pick)
        return pick, errs

    def n_cells(cell_m):
        """The grid's cell count at ``cell_m`` (None where the grid cannot be made: a size
        the config refuses, or too many states)."""
        try:
            return JointGrid.make(pos.route.length_m, base.n_segments,
                                  replace(base.joint, cell_m=cell_m)).centres_m.size
        except ValueError:
            return None

    has_map = getattr(pos, "vibration_map_", None) is not None
    best_ctrl, ctrls = one_field("control_sd_mps2", CONTROL_SDS if control_sds is None else control_sds,
                                 True, table[best])
    # the dead reckoning's level heard once per reading or at every window (only where its
    # change drives the speed); then the cells
    best_lpr, lprs = one_field("level_per_reading",
                               LEVEL_PER_READING if level_per_readings is None else level_per_readings,
                               best_ctrl > 0, ctrls[best_ctrl], key=bool, cast=bool)
    best_cell, cells = one_field("cell_m", CELL_SIZES if cell_sizes is None else cell_sizes,
                                 True, lprs[best_lpr], key=n_cells)
    # then, with those, the pull towards the route's speed profile; the weight of the
    # road-profile match; last, the chance of a jump anywhere (recovery against
    # stability: with strong evidence of its own, a filter that may relocate freely
    # follows a run of look-alike windows to the wrong end of the route)
    best_rate, rates = one_field("profile_rate_per_s",
                                 PROFILE_RATES if profile_rates is None else profile_rates,
                                 getattr(pos, "speed_profile_", None) is not None, cells[best_cell])
    best_gain, gains = one_field("vibration_gain",
                                 VIBRATION_GAINS if vibration_gains is None else vibration_gains,
                                 has_map, rates[best_rate])
    best_still, stills = one_field("still_speed_mps",
                                   STILL_SPEEDS if still_speeds is None else still_speeds,
                                   True, gains[best_gain])
    best_reloc, relocs = one_field("relocate_prob",
                                   RELOCATE_PROBS if relocate_probs is None else relocate_probs,
                                   True, stills[best_still])
    best_efloor, efloors = one_field("emission_floor",
                                     EMISSION_FLOORS if emission_floors is None else emission_floors,
                                     True, relocs[best_reloc], part="hmm")
    pos.tuning_ = {"emission_power": best[0], "speed_sd_floor": best[1], "control_sd_mps2": best_ctrl,
                  # no control: the level is heard at every window whatever the switch says
                  "level_per_reading": best_lpr if best_ctrl > 0 else None, "cell_m": best_cell,
                  "profile_rate_per_s": best_rate,
                  # no map: no gain was chosen (the configured one stays, unused)
                  "vibration_gain": best_gain if has_map else None,
                  "still_speed_mps": best_still, "relocate_prob": best_reloc, "emission_floor": best_efloor,
                  "n_drives": len(cases), "mean_error_m": [[k[0], k[1], v] for k, v in table.items()],
                  "control_sd_mean_error_m": [[k, v] for k, v in ctrls.items()],
                  "level_per_reading_mean_error_m": [[k, v] for k, v in lprs.items()],
                  "cell_m_mean_error_m": [[k, v] for k, v in cells.items()],
                  "profile_rate_mean_error_m": [[k, v] for k, v in rates.items()],
                  "vibration_gain_mean_error_m": [[k, v] for k, v in gains.items()],
                  "still_speed_mean_error_m": [[k, v] for k, v in stills.items()],
                  "relocate_prob_mean_error_m": [[k, v] for k, v in relocs.items()],
                  "emission_floor_mean_error_m": [[k, v] for k, v in efloors.items()]}
    return table


def _level_word(tuning: dict) -> str:
    """How the tuned filter hears the dead reckoning's level ('-' where it was not tuned, or
    where there is no control and the switch does nothing)."""
    v = tuning.get("level_per_reading")
    if v is None or not tuning.get("control_sd_mps2"):
        return "-"
    return "once per reading" if v else "every window"


def tuning_line(tuning: dict, *, with_error: bool = True) -> str:
    """What :func:`tune` chose, in one line (a '-' for a setting an older run did not tune);
    with ``with_error``, the held-out mean error with all of them (the last stage's)."""
    def get(k, unit=""):
        v = tuning.get(k)
        return "-" if v is None else f"{v}{unit}"

    # the last stage's table (runs tuned before the emission floor was: the relocation's)
    stage = "emission_floor" if "emission_floor_mean_error_m" in tuning else "relocate_prob"
    last = dict((k, v) for k, v in tuning.get(f"{stage}_mean_error_m", []))
    err = last.get(tuning.get(stage))
    line = (f"emission power {get('emission_power')}, speed floor {get('speed_sd_floor', ' m/s')}, "
            f"speed control {get('control_sd_mps2', ' m/s²')}, "
            f"level {_level_word(tuning)}, "
            f"{'cells ' + get('cell_m', ' m') if 'cell_m' in tuning else 'cells not tuned'}, "
            f"profile pull {get('profile_rate_per_s', ' /s')}, road-profile gain {get('vibration_gain')}, "
            f"standstill speed {get('still_speed_mps', ' m/s')}, relocation {get('relocate_prob')}, "
            f"emission floor {get('emission_floor')}")
    if with_error and err is not None:
        line += f"; mean error {err:.1f} m with all of them"
    return line
