"""The joint filter's settings (:class:`JointFilterConfig`) and its grid over a route
(:class:`JointGrid`): position cells and speed bins. The model they parametrise is
:mod:`fusion.estimators.joint`'s.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["JointFilterConfig", "JointGrid", "MAX_STATES", "SINGLE_ABOVE_STATES"]

#: the most (cell, speed) states a grid may hold: 160 MB per array in float64, and the filter
#: holds three such arrays (two for the route's layer, used in turn, and the speed step's scratch)
MAX_STATES = 20_000_000

#: with ``JointFilterConfig.precision='auto'``, grids of more states than this hold their
#: beliefs in single precision (the car route's 600 or 1200 cells of 46 speeds stay double)
SINGLE_ABOVE_STATES = 200_000


@dataclass(frozen=True)
class JointFilterConfig:
    """Settings of :class:`fusion.estimators.joint.JointFilter`.

    Parameters
    ----------
    cell_m : float
        Largest position cell, m (the cell is also at most a segment / 8).
        :meth:`fusion.RoutePositioner.tune` tries 10 and 5 m (numerical diffusion:
        :data:`fusion.tuning.CELL_SIZES`).
    speed_max_mps, speed_step_mps : float
        The speed grid: 0 to ``speed_max_mps`` in steps of ``speed_step_mps``.
    accel_sd_mps2, accel_tail_sd_mps2, accel_tail_prob : float
        The speed's change per second of ``dt``, m/s²: a random walk of sd ``accel_sd_mps2``
        with a share ``accel_tail_prob`` of sd ``accel_tail_sd_mps2`` (hard accelerations and
        stops: a mixture of two banded matrices). Real drives change speed so: the five Győr
        exports' GNSS speed over 2 s while moving (840 steps) has an RMS of 0.67 m/s² and
        0.25-0.73 per drive, 3-7 % of the steps beyond 1.5 m/s² and a 99th percentile of
        2.3-3.1 m/s². A single random walk of 1 m/s² (the default until session 23) let the
        dead reckoning's jumps through; 0.5 alone could not follow a stop at 3 m/s² (the tests'
        tiny campaign, drive d005: 9.8 -> 14.7 m). Measured on cached inputs of the simulated
        campaigns (session 23, mean error, m, 1.0 / 0.5 / 0.5 with 3 % of 3.0): ``car-quick``'s
        untuned sweep N = 10..160 (no road-profile map) 14.3 / 12.2 / 12.9; its one-drive models
        17.6 / 13.9 / 16.7; ``car-one``'s 14.1 / 13.1 / 13.3; the tiny campaign 7.9 / 8.4 / 7.7;
        ``car-quick``'s model with its map on its 8 validation and test drives 6.95 / - / 6.25;
        ``car``'s on its 20, tuned settings otherwise, 5.95 / - / 5.88.
    control_sd_mps2, control_wide_prob, control_wide_sd_mps2 : float
        The walk's core where the step is driven by the dead reckoning's own change of speed
        (``JointFilter.predict(dt, dv=...)``: each speed bin moves by ``dv`` first, as a
        control input), m/s², with a share ``control_wide_prob`` of ``control_wide_sd_mps2``
        (the changes the dead reckoning gets wrong); the wide part ``accel_tail_*`` stays.
        0: no control, the plain walk of ``accel_sd_mps2`` (models of format 11 and older);
        :meth:`fusion.RoutePositioner.tune` tries 0, 0.15 and 0.4. The wide share is
        grounded in the five real Győr exports: the front end's change of speed over 2 s
        steps against the GNSS speed's (read 1 s later, the lag that fits best) has a core of
        0.36 m/s (median absolute x 1.48; the GNSS speed's own noise in it) and 13 % of the
        steps beyond 1 m/s, 4.4 % beyond 2 m/s. The window speeds are the
        dead reckoning's, whose error is a slow drift: their change from one window to the next
        is good to 0.04-0.08 m/s (median absolute residual x 1.48, simulated ``car`` and
        ``car-quick``), RMS 0.24-0.36 m/s with 1-3 % beyond 1 m/s (stops' updates). Without the
        control the filter's speed trailed the changes it was told of: on the simulated car
        (20 validation and test drives) it was 2.2 m/s fast in braking beyond 1 m/s² and 1.3 m/s
        slow in accelerating, RMS 1.26 m/s against its input's 0.69 m/s.
    level_per_reading : bool
        Where the dead reckoning's change drives the speed (``control_sd_mps2 > 0``), hear
        its level about once per reading rather than once per window. Between two readings
        of the dead reckoning's level (a stop, a turn's speed, an axle echo: where its sd
        falls), its speed's error is one drift, the same in every window: a bias it has not
        learned, such as a road's grade (g sin(grade), 0.05 m/s² at 0.5 %). Heard as news at
        every window, 30 windows of it counted as 30 independent readings, and the filter's
        speed followed the drift, with a position sd that did not see it (simulated ``car``,
        SIM_VERSION 10: one drive's speed 3.2 m/s for a true 5.4, its belief handed to a
        look-alike segment 2 km back; an unseen car's 13 m/s for 7.4, 140 m ahead at ±14 m).
        So the k-th window since the last fall of the dead reckoning's sd is heard with its
        variance times k (not ``speed_sd_floor``, which is each window's own): N windows weigh
        about ln N + 0.6 readings where the floor is small against the sd, not N, and the level
        comes from the readings, the changes from the control (:class:`fusion.fuser.Fuser`).
        False: every window in full (models of format 12 and older). On the saved SIM 10
        models of ``python -m fusion.pipeline`` (session 28; the mean of the test drives'
        mean errors): the car's 9.7 -> 8.8 m, ±2σ 94.6 -> 95.8 %; ``--unseen-vehicles 3``
        15.8 -> 15.3 m, 91.3 -> 93.8 %; the scooter (tuned without the control) unchanged.
    relocate_prob : float
        Chance per window that the vehicle is anywhere on the route. The default, 1e-6, is
        below the 1e-4 that served before the road-profile match: with strong evidence of its
        own, a filter free to jump followed runs of look-alike windows far along the route.
        Tune's mean error on the validation drives at 1e-4 / 1e-5 / 1e-6 (``python -m
        fusion.pipeline``, in docs/RESULTS.md's JSON): the simulated ``car`` 9.9 / 7.5 / 6.9 m
        at commit 00de473 and 9.1 / 7.0 / 6.3 m with 5 m cells; the scooter 22.6 / 16.7 / 16.1 m;
        three unseen cars 8.6 / 6.9 / 6.6 m, and 7.5 / 6.35 / 6.24 m with 5 m cells, where the
        tie kept 1e-5 and the unseen cars' test drives lost their way (the pipeline's report:
        ours 11.1 m, the largest error 1.1 km; ``locate`` of the saved model scored against
        the truth at every window, 14.5 m and 1.5 km, against 9.7 m and 0.75 km at 1e-6).
        :meth:`fusion.RoutePositioner.tune` tries 1e-5, 1e-6 and 1e-7.
    speed_outlier : float
        Weight of the uniform tail of the speed likelihood.
    speed_sd_floor : float
        Added (in quadrature) to the dead-reckoned speed's sd, m/s: the trust in the dead
        reckoning, which :meth:`fusion.RoutePositioner.tune` chooses on held-out drives (0
        included: the speed bins' own rounding, step² / 12, is always added).
    profile_rate_per_s : float
        How fast the speed reverts to the route's speed profile where there is one, 1/s
        (an Ornstein-Uhlenbeck pull: ``v' = v + u (1 - exp(-rate dt)) (v_profile - v) + w``,
        ``u`` the window's weight, ``profile_trust_sd_mps``);
        0 turns it off; :meth:`fusion.RoutePositioner.tune` tries a few rates.
    profile_trust_sd_mps : float
        The pull's rate is weighted each window by how little the dead reckoning knows its
        speed: ``r² / (r² + t²)`` with ``r`` the window's dead-reckoned speed sd and ``t``
        this, m/s (:func:`fusion.estimators.joint.pull_weight`); 0: the full rate always (as
        models of format 10 and older were tuned).
    vibration_gain : float
        Weight of the road-profile match (:mod:`fusion.vibration_map`): the power of its
        likelihood ratio per stretch driven, which sharpens where on the route (the total
        against off the route stays at power 1: :meth:`fusion.vibration_map.ProfileMatcher.likelihood`);
        0 turns it off. :meth:`fusion.RoutePositioner.tune` tries a few gains
        when the model has a vibration map.
    vibration_stretch_m : float
        Length of the dead-reckoned stretch of vibration that is matched, m.
    still_speed_mps : float
        Below this speed the segmentor's evidence counts only in part, down to none at a
        standstill (the module docstring); 0 counts it at every speed. On the simulated
        ``car-quick`` (``python -m fusion.pipeline --scenario car-quick``, SIM_VERSION 9)
        counting it at a standstill lost one test drive of four at a long stop, where the
        segmentor said "segment 0" for 20 windows in a row: ours 46.5 m mean error, 10.7 m
        with 3 m/s (9.6 m once the segmentor also learns from moving windows only,
        :class:`fusion.PositionerConfig`'s ``min_train_speed_mps``).
    leave_prob, join_prob : float
        Chance per window of leaving the route, and of coming back to it once off
        (the off-route layer of the module docstring); ``leave_prob = 0`` has no such layer.
        The defaults: a leave every 1000 windows (33 min at a 2 s stride), and a detour of
        20 windows (40 s) on average.
    precision : {'auto', 'double', 'single'}
        The floating point of the beliefs. ``'auto'``: single where the grid holds more than
        :data:`SINGLE_ABOVE_STATES` states, double below. The step is a few passes over the
        belief; once it no longer fits a core's cache, they run at the memory's speed, and
        single precision halves the bytes (and doubles the numbers per vector instruction).
        Each likelihood is divided by its largest value before it is multiplied in, each
        window's belief is normalised (at once where the evidence leaves less than 1e-6 of
        the mass), and the relocation puts ``relocate_prob / n_cells`` of a speed bin's mass
        in every cell, so the states that matter stay far above single precision's smallest
        normal number (1.2e-38); what falls below it is 0, where double precision would keep
        1e-200 (a state that no read-out sees). On a test drive of 600 cells the read-outs
        stayed within 1e-4 m of double precision's (measured 6e-5 m). Timing: docs/RESULTS.md
        (``python -m fusion.benchmark filter-speed``).
    start_from_profile : bool
        With a speed profile and ``start='start'``, the speed before any evidence is the
        training drives' at the route's start (:meth:`fusion.speed_profile.SpeedProfile.start_speed_pmf`);
        False: any speed up to 30 m/s alike (as models of format 7 and older were tuned).
    """

    cell_m: float = 10.0
    speed_max_mps: float = 45.0
    speed_step_mps: float = 1.0
    accel_sd_mps2: float = 0.5
    accel_tail_sd_mps2: float = 3.0
    accel_tail_prob: float = 0.03
    control_sd_mps2: float = 0.15
    control_wide_prob: float = 0.1
    control_wide_sd_mps2: float = 0.75
    level_per_reading: bool = True
    relocate_prob: float = 1e-6
    speed_outlier: float = 0.05
    speed_sd_floor: float = 0.5
    profile_rate_per_s: float = 0.05
    profile_trust_sd_mps: float = 8.0
    vibration_gain: float = 3.0
    vibration_stretch_m: float = 200.0
    leave_prob: float = 1e-3
    join_prob: float = 0.05
    still_speed_mps: float = 3.0
    start_from_profile: bool = True
    precision: str = "auto"

    def __post_init__(self):
        if not (isinstance(self.accel_tail_prob, (int, float)) and 0.0 <= self.accel_tail_prob < 1.0):
            raise ValueError(f"JointFilterConfig.accel_tail_prob must be in [0, 1) (got {self.accel_tail_prob!r})")
        if not (isinstance(self.control_wide_prob, (int, float)) and 0.0 <= self.control_wide_prob < 1.0):
            raise ValueError(f"JointFilterConfig.control_wide_prob must be in [0, 1) (got {self.control_wide_prob!r})")
        if not (isinstance(self.control_wide_sd_mps2, (int, float)) and 0.0 <= self.control_wide_sd_mps2 <= 10):
            raise ValueError("JointFilterConfig.control_wide_sd_mps2 must lie in [0, 10] m/s² "
                             f"(got {self.control_wide_sd_mps2!r})")
        if not isinstance(self.level_per_reading, bool):
            raise ValueError(f"JointFilterConfig.level_per_reading must be True or False (got {self.level_per_reading!r})")
        for name in ("cell_m", "speed_max_mps", "speed_step_mps", "accel_sd_mps2", "accel_tail_sd_mps2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"JointFilterConfig.{name} must be a positive number (got {v!r})")
        if not self.speed_step_mps < self.speed_max_mps / 2:
            raise ValueError(f"JointFilterConfig: speed_step_mps ({self.speed_step_mps}) must be below half of "
                             f"speed_max_mps ({self.speed_max_mps})")
        if not (0.1 <= self.cell_m and self.speed_max_mps <= 150 and self.speed_max_mps / self.speed_step_mps <= 500):
            raise ValueError("JointFilterConfig: cell_m must be >= 0.1 m, speed_max_mps <= 150 and at most 500 "
                             f"speed bins (got cell_m={self.cell_m}, {self.speed_max_mps}/{self.speed_step_mps})")
        if not (isinstance(self.speed_sd_floor, (int, float)) and np.isfinite(self.speed_sd_floor)
                and self.speed_sd_floor >= 0):
            raise ValueError(f"JointFilterConfig.speed_sd_floor must be >= 0 (got {self.speed_sd_floor!r})")
        if not (isinstance(self.profile_trust_sd_mps, (int, float)) and np.isfinite(self.profile_trust_sd_mps)
                and self.profile_trust_sd_mps >= 0):
            raise ValueError("JointFilterConfig.profile_trust_sd_mps must be >= 0 "
                             f"(got {self.profile_trust_sd_mps!r})")
        if not (isinstance(self.profile_rate_per_s, (int, float)) and np.isfinite(self.profile_rate_per_s)
                and self.profile_rate_per_s >= 0):
            raise ValueError(f"JointFilterConfig.profile_rate_per_s must be >= 0 (got {self.profile_rate_per_s!r})")
        if not (isinstance(self.vibration_gain, (int, float)) and 0 <= self.vibration_gain <= 1e3):
            raise ValueError(f"JointFilterConfig.vibration_gain must lie in [0, 1000] (got {self.vibration_gain!r})")
        if not (isinstance(self.vibration_stretch_m, (int, float)) and 20 <= self.vibration_stretch_m <= 5000):
            raise ValueError(f"JointFilterConfig.vibration_stretch_m must lie in [20, 5000] m "
                             f"(got {self.vibration_stretch_m!r})")
        if not (isinstance(self.join_prob, (int, float)) and 0 < self.join_prob <= 1):
            raise ValueError(f"JointFilterConfig.join_prob must lie in (0, 1] (got {self.join_prob!r})")
        if isinstance(self.still_speed_mps, bool) or not (isinstance(self.still_speed_mps, (int, float))
                                                          and 0 <= self.still_speed_mps <= 30):
            raise ValueError(f"JointFilterConfig.still_speed_mps must lie in [0, 30] m/s (got {self.still_speed_mps!r})")
        if self.precision not in ("auto", "double", "single"):
            raise ValueError(f"JointFilterConfig.precision must be 'auto', 'double' or 'single' (got {self.precision!r})")
        if not isinstance(self.start_from_profile, (bool, np.bool_)):
            raise ValueError(f"JointFilterConfig.start_from_profile must be True or False (got {self.start_from_profile!r})")
        if not (isinstance(self.control_sd_mps2, (int, float)) and np.isfinite(self.control_sd_mps2)
                and 0 <= self.control_sd_mps2 <= 10):
            raise ValueError(f"JointFilterConfig.control_sd_mps2 must lie in [0, 10] m/s² (got {self.control_sd_mps2!r})")
        for name in ("relocate_prob", "speed_outlier", "leave_prob"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0 <= v < 1):
                raise ValueError(f"JointFilterConfig.{name} must lie in [0, 1) (got {v!r})")


    def working_dtype(self, n_states: int) -> type:
        """The beliefs' floating type for a grid of ``n_states`` (``precision``)."""
        if self.precision == "single" or (self.precision == "auto" and n_states > SINGLE_ABOVE_STATES):
            return np.float32
        return np.float64


class JointGrid(NamedTuple):
    """The grid of a route: cells, their segments, the speed bins."""

    cell_m: float
    centres_m: np.ndarray     #: shape (n_cells,), m
    segment: np.ndarray       #: shape (n_cells,), the segment of each cell
    speeds_mps: np.ndarray    #: shape (n_speeds,)
    length_m: float
    n_segments: int

    @classmethod
    def make(cls, length_m: float, n_segments: int, cfg: JointFilterConfig) -> "JointGrid":
        seg_len = length_m / n_segments
        # cells fit the segments exactly: a whole number of cells per segment
        per_seg = max(8, int(np.ceil(seg_len / cfg.cell_m)))
        n = per_seg * n_segments
        nv = int(np.floor(cfg.speed_max_mps / cfg.speed_step_mps + 1e-9)) + 1
        if n * nv > MAX_STATES:
            raise ValueError(f"the joint grid would hold {n} cells x {nv} speeds = {n * nv} states (at most "
                             f"{MAX_STATES}): use larger cells (JointFilterConfig.cell_m) or fewer segments")
        cell = length_m / n
        centres = (np.arange(n) + 0.5) * cell
        segment = np.repeat(np.arange(n_segments), per_seg)
        speeds = np.arange(0.0, cfg.speed_max_mps + 1e-9, cfg.speed_step_mps)
        return cls(cell, centres, segment, speeds, float(length_m), int(n_segments))
