"""Every estimator of :class:`fusion.RoutePositioner`, one window at a time.

The batch :meth:`fusion.RoutePositioner.locate` and the real-time :class:`fusion.OnlineLocator`
both feed each window's evidence (the segmentor's probabilities, the dead-reckoned speed and
its sd, the window's vibration envelope) to one :class:`Fuser`, so that the two paths give
the same numbers.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from strapdown.speed_filter import UNKNOWN_SPEED_SD, SpeedFilter

from .estimators.hmm import emission_likelihood, forward_step, move_probabilities
from .estimators.joint import JointEstimate, JointFilter, JointGrid, pull_weight
from .vibration_map import ProfileMatcher

if TYPE_CHECKING:
    from .positioner import RoutePositioner

__all__ = ["Fuser", "FuserStep", "CONTROL_RESTART_SD_MPS", "began_again", "windows_since_reading"]

#: the dead reckoning's change of speed is a control input of the joint filter unless its
#: speed's variance grew by more than this squared between the two windows, m/s (it began
#: again, after a remount or with its sign put right, from 0 m/s with an sd of 15: the speed
#: filter's "unknown" is ``strapdown.SpeedFilter.CONFIRM_ABOVE_SD_MPS``); a drift's growth
#: over one 2 s step is a few tenths of a m²/s²
CONTROL_RESTART_SD_MPS = SpeedFilter.CONFIRM_ABOVE_SD_MPS


def began_again(sd_prev: float, sd_now: float) -> bool:
    """Whether the dead reckoning began again between two windows: its speed's variance
    jumped by more than :data:`CONTROL_RESTART_SD_MPS` squared (a new dead reckoning, a new
    error; its change of speed is then no control input)."""
    return sd_now ** 2 - sd_prev ** 2 > CONTROL_RESTART_SD_MPS ** 2


def windows_since_reading(count: int, sd_prev: float | None, sd_now: float | None) -> int:
    """How many windows since the dead reckoning last read its level
    (``JointFilterConfig.level_per_reading``), from the last window's ``count`` and the two
    windows' dead-reckoned sds (None where the speed is unknown): a window whose sd is below
    the last window's (a stop, a turn's speed or an axle echo corrected it) starts the count
    again at 1, as do one whose speed is unknown, the first after one, and one where the dead
    reckoning :func:`began_again`; any other window adds one."""
    if sd_now is None or sd_prev is None or sd_now < sd_prev or began_again(sd_prev, sd_now):
        return 1
    return count + 1


class FuserStep(NamedTuple):
    """Every estimator's answer after one window."""

    joint: JointEstimate     #: the joint filter (the 'fused' estimator)
    hmm_posterior: np.ndarray  #: the segment-level HMM's posterior
    segment_hmm: int
    segment_paper: int         #: the paper's logic L on the segmentor's output
    segment_raw: int


class Fuser:
    """Every estimator, one window at a time: the batch :meth:`RoutePositioner.locate` and
    the real-time :class:`fusion.OnlineLocator` share it.

    - the joint filter over (position cell, speed) (:mod:`fusion.estimators.joint`), each
      window's evidence entering once;
    - beside it, the segment-level forward HMM, its stay/advance moves from the
      dead-reckoned distance alone, and the paper's logic L on the raw segments.
    """

    def __init__(self, positioner: RoutePositioner, t_first: float, *, keep_history: bool = False):
        cfg = positioner.config
        self.cfg, self.route, self.seg = cfg, positioner.route, positioner.segments
        self.prior = positioner.class_prior_
        n = cfg.n_segments
        if cfg.start == "start":
            self.alpha = np.zeros(n)
            self.alpha[0] = 1.0
            self.paper = 0
        else:
            self.alpha = np.full(n, 1.0 / n)
            self.paper = None
        self.grid = JointGrid.make(self.route.length_m, n, cfg.joint)
        self.v_scale = float(getattr(positioner, "speed_scale_", 1.0))
        self.v_spread = float(getattr(positioner, "speed_scale_spread_", 0.0))
        vmap = getattr(positioner, "vibration_map_", None)
        self.matcher = (ProfileMatcher(vmap, cfg.joint.vibration_stretch_m)
                        if vmap is not None and cfg.joint.vibration_gain > 0 else None)
        self._edges = np.concatenate([self.grid.centres_m - 0.5 * self.grid.cell_m,
                                      [self.grid.centres_m[-1] + 0.5 * self.grid.cell_m]])
        prof = getattr(positioner, "speed_profile_", None)
        # where and how fast the drive begins: the training drives' (with a start at the route's)
        learned = prof is not None and cfg.start == "start" and cfg.joint.start_from_profile
        self.jf = JointFilter(self.grid, cfg.joint, start=cfg.start,
                              speed_profile_mps=None if prof is None else prof.at(self.grid.centres_m),
                              start_speed_pmf=prof.start_speed_pmf(self.grid.speeds_mps) if learned else None,
                              start_position_pmf=(prof.start_position_pmf(self.grid.centres_m, self.grid.cell_m)
                                                  if learned else None),
                              keep_history=keep_history)
        # the start's beliefs are the drive's where its recording begins: half a window before
        # the first window's centre (a stride before it, as it was, moved the belief by a
        # second of motion the drive had not yet made: with strides of a window, 2 s)
        self.t_prev = t_first - 0.5 * cfg.preprocess.window_s
        self._since_reading = 0      # windows since the dead reckoning's last reading
        self._v_last = None          # the last window's (scaled) dead-reckoned speed and sd, if known
        # the joint filter's own speed, the last window's (for the matcher's layout where the
        # dead reckoning does not know the speed)
        self._v_filter = float(self.jf.estimate().speed_mps)

    def step(self, t, proba_row, v_win, v_sd, *, window: int | None = None, envelope=None) -> FuserStep:
        cfg, seg = self.cfg, self.seg
        proba_row = np.asarray(proba_row, float)
        if not np.all(np.isfinite(proba_row)):
            raise ValueError(f"the segmentor's probabilities hold NaN or inf at window {window} (t = {t:.2f} s)")
        lik = emission_likelihood(proba_row, self.prior, cfg.hmm)
        # the learned scale; a speed the front end does not know (sd 30) stays unknown
        # the scale is one error for the whole drive, not a new one each window: its spread
        # over the training drives enters every window's sd in proportion to the speed
        known = v_sd < UNKNOWN_SPEED_SD
        sd_dr = v_sd        # the dead reckoning's own (the control's), without the scale's spread
        if known:
            v_win = v_win / self.v_scale
            sd_dr = v_sd / self.v_scale
            v_sd = float(np.hypot(sd_dr, self.v_spread * v_win))
        dt = t - self.t_prev
        self.t_prev = t
        # the dead reckoning's change of speed since the last window, a control input of the
        # joint filter's speed, unless the dead reckoning began again in between (its variance
        # jumped: CONTROL_RESTART_SD_MPS); the variance it lost over the step widens the control's
        # walk: that is the size of a correction of its level, not motion (a turn's speed
        # reading, a stop; a dead reckoning begun again from 0 m/s with an sd of 15 jumps to
        # the speed its first turn tells it, and that jump is all correction)
        dv, dv_sd = None, 0.0
        sd_prev = None if self._v_last is None else self._v_last[1]
        if known and sd_prev is not None and not began_again(sd_prev, sd_dr):
            dv, dv_sd = v_win - self._v_last[0], float(np.sqrt(max(sd_prev ** 2 - sd_dr ** 2, 0.0)))
        # (JointFilterConfig.level_per_reading: the count of windows since the last reading)
        self._since_reading = windows_since_reading(self._since_reading, sd_prev, sd_dr if known else None)
        self._v_last = (v_win, sd_dr) if known else None
        # the joint filter; the profile's pull as far as the dead reckoning does not know its
        # own speed (all of it where the front end says it does not)
        self.jf.predict(dt, pull_weight(v_sd, cfg.joint.profile_trust_sd_mps) if known else 1.0, dv, dv_sd)
        cell_lik = None
        if self.matcher is not None:
            # every window moves the matcher's distance on, with its envelope or without
            # (laid out by the dead-reckoned speed, or where it is unknown by the filter's own:
            # its guess, 0 m/s, compressed the stretch onto a few metres, and a wrong layout
            # stays in the stretch for 1.3 of its lengths)
            dd = self.matcher.push(np.zeros(0) if envelope is None else envelope,
                                   v_win if known else self._v_filter, dt)
            cell_lik = self.matcher.likelihood(self._edges, self.jf.position_marginal(),
                                               cfg.joint.vibration_gain, dd)
        # (a speed the front end does not know is no evidence: its guess, 0 m/s with an sd of
        # 30, leant the filter towards standing still window after window)
        # the level once per reading (JointFilterConfig.level_per_reading): the k-th window
        # since the last is heard with k times its variance, where the changes come as control
        v_sd_level = v_sd
        if known and cfg.joint.level_per_reading and cfg.joint.control_sd_mps2 > 0:
            v_sd_level = v_sd * float(np.sqrt(self._since_reading))
        lz = self.jf.update(lik, v_win if known else None, v_sd_level, window=window, cell_likelihood=cell_lik)
        est = self.jf.estimate(lz)
        self._v_filter = float(est.speed_mps)
        # the segment-level HMM, on the dead-reckoned distance
        sd_v = np.sqrt(v_sd ** 2 + cfg.joint.speed_sd_floor ** 2)
        moves = move_probabilities(max(v_win, 0.0) * dt, sd_v * dt + 1.0, seg.length_m, cfg.hmm.max_move)
        self.alpha, _ = forward_step(self.alpha, moves, lik, cfg.hmm)
        # the paper's logic L
        raw = int(np.argmax(proba_row))
        if self.paper is None or 0 <= raw - self.paper <= 1:
            self.paper = raw
        return FuserStep(est, self.alpha.copy(), int(np.argmax(self.alpha)), int(self.paper), raw)
