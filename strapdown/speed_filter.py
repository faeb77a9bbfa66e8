"""The speed filter of the along-route dead reckoning: speed along the track and the
forward-accelerometer bias (and, with the axle echo, the wheelbase), one decimated sample at
a time, with its zero-velocity updates, their gates, and the turn speed of the non-holonomic
constraint. :func:`strapdown.along_route_dead_reckoning` (batch) and
:class:`strapdown.StreamingAlongRouteDR` (streaming) share it.

A stop may be a crawl the detector took for one: from each stop on, the filter carries two
hypotheses, stopped and creeping, a Gaussian sum of at most two (see
``SpeedFilter.STOP_PRIOR``).
"""
from __future__ import annotations

from collections import deque

import numpy as np

from scipy.special import ndtr

from .kalman import correct, predict

__all__ = ["SpeedFilter", "UNKNOWN_SPEED_SD"]


#: the speed sigma of a dead reckoning that cannot know its speed (the mounting's sign is
#: unknown), m/s
UNKNOWN_SPEED_SD = 30.0


class SpeedFilter:
    """The Kalman filter of :func:`strapdown.along_route_dead_reckoning` (speed along the
    track, forward-accelerometer bias, and with the axle echo the wheelbase), one decimated
    sample at a time; the batch function and :class:`strapdown.StreamingAlongRouteDR` share
    it. From a stop on it may carry two hypotheses, stopped and creeping (``STOP_PRIOR``):
    :attr:`speed` and :attr:`speed_sd` are their mixture's (the speed held at zero or above,
    though the state may lie below zero: see :meth:`step`), :attr:`wheelbase` the main one's.
    """

    #: a stationary flag is believed only when the predicted speed is within this many
    #: sigmas of zero (at most ``ZUPT_GATE_MAX_MPS``), or below ``ZUPT_GATE_MPS``: a car
    #: doing 20 m/s a moment ago is not
    #: standing, whatever a quiet accelerometer suggests (smooth, pre-filtered or low-rate
    #: data; an innovation gate as in any Kalman filter, Bar-Shalom et al. 2001 §5.4).
    #: Three sigmas (99.7 % of true stops pass when the sigma is honest): with four, the
    #: real export rsq_q1-00 resampled to 25 and 10 Hz took a quiet second at 4.5 m/s
    #: (sigma 1.1) for a stop, its speed went to zero with a 2 cm/s sigma, and RMS(speed
    #: error / sigma) while moving was 12; with three it is 1.4, as at the native rate, and
    #: no stationary agreement on the five exports changes (python -m fusion.benchmark real-dr)
    ZUPT_GATE_SIGMA = 3.0
    ZUPT_GATE_MPS = 3.0
    ZUPT_GATE_MAX_MPS = 6.0

    #: nor when the forward specific force has changed by more than this between the last
    #: ``STILL_ACCEL_S`` and the one before: a car setting off smoothly is not standing,
    #: whatever a quiet (smoothed, low-rate) accelerometer suggests. A change, not a level:
    #: a stop on a slope, or a filter whose bias went wrong, still passes
    STILL_ACCEL_MPS2 = 0.25
    STILL_ACCEL_S = 1.0
    #: where the speed is unknown (its sigma above ``CONFIRM_ABOVE_SD_MPS``: no stop or turn
    #: has told it yet) the gate says nothing, and a quiet accelerometer alone is weak
    #: evidence: a car cruising on a smooth road at 10 Hz, low-passed at 1 Hz, is as quiet as
    #: a standing one for a second or two (real export rsq_q3-01 so degraded: a stop taken at
    #: 9.7 m/s with the speed unknown held the speed near zero, its sigma small, for 20 s, and
    #: the front end covered 14 % of the GNSS distance). A stop is then believed only once the
    #: stationary flag has been on for ``STOP_CONFIRM_S`` (after the detector's own run of about
    #: a second; the detector's false runs on the five exports so degraded last 0.9-2.6 s but one
    #: of 16.6 s, at a known speed the gate refuses; meanwhile the speed is predicted as before),
    #: unless the speed relative to the start (the integrated forward force less the bias
    #: estimate, known where the absolute speed is not) never left ``STOP_CONFIRM_MOVE_MPS`` of
    #: zero: a vehicle that may not have moved yet, as at the start of most drives (waiting there
    #: cost the simulated ``car``'s validation drives 2 m of mean error, 6.4 -> 8.4 m: their first
    #: stops are short). A dead reckoning started again mid-drive (a remount, a wrong sign) is
    #: told that it may be moving (``may_be_at_rest=False``), and waits too
    CONFIRM_ABOVE_SD_MPS = 5.0
    STOP_CONFIRM_S = 3.0
    #: The speed's level is known once a reading has set it (a zero-velocity update, a turn's
    #: speed, an axle echo), or where the filter began with an sd below this, m/s (a start
    #: seen at rest). Before that the speed is the integrated forward force from a guess (0
    #: m/s with an sd of 15: a drive that sets off rolling, a dead reckoning begun again),
    #: held at zero whenever it would go negative, so that its mean says "slow" where it knows
    #: nothing: on the real export rsq_q3-01 resampled to 10 Hz and low-passed at 1 Hz, no
    #: reading came in 108 s and the front end said 0-4 m/s (sd 15-25) while the car drove at
    #: 9-10 m/s. The dead reckonings then report the speed as unknown
    #: (:data:`UNKNOWN_SPEED_SD`), as they do where the mounting's sign is unknown
    LEVEL_KNOWN_BELOW_SD = CONFIRM_ABOVE_SD_MPS
    STOP_CONFIRM_MOVE_MPS = 1.5
    #: the time over which successive non-holonomic speed readings share their error, s
    NHC_CORR_S = 0.5
    #: the forward-accelerometer bias before any stop, 1 sigma, m/s². The batch filter alone
    #: would do better with less: its levelling takes gravity from the whole stretch, and a
    #: turn-on bias is subtracted with gravity (the real Győr exports, native rate, speed RMS
    #: error against GNSS, m/s, rsq_q1-00 / q2-00 / q2-01 / q3-01 / test-00: 0.3 gives
    #: 3.53 / 1.28 / 5.23 / 1.74 / 2.08, 0.05 gives 3.16 / 0.75 / 4.32 / 1.26 / 2.00). But the
    #: front end that ``locate`` runs levels with the gravity of its warm-up (the first
    #: ``warmup_s`` of samples, driving included), whose error is a real forward bias: with
    #: 0.05 its distance over the truth on six simulated car-quick drives fell from 0.91-1.03
    #: to 0.61-0.95, so 0.3 stays
    INITIAL_BIAS_SD = 0.3
    #: a turn's speed ``a_lat / yaw_rate`` is read only where the lateral specific force is at
    #: least this, m/s²: below it the force is the road's crossfall (2.5-3 % tilts gravity
    #: by 0.25-0.3 m/s² sideways) and the levelling's error, not the turn, and the ratio says
    #: "slow" whatever the speed. A phone on a scooter's handlebar turns with the steering,
    #: whose wobble gives yaw rates of 0.1-0.2 rad/s at no lateral force: with an unknown
    #: speed (no stop seen yet) one such reading set it to zero. Swept (speed RMS error
    #: m/s, 0 / 0.2 / 0.3 / 0.4 / 0.6): 12 simulated scooter drives 4.03 / 2.28 / 2.19 /
    #: 2.09 / 1.95, 16 car-quick 0.50 / 0.50 / 0.51 / 0.51 / 0.56; the real Győr exports
    #: within 0.05 m/s of each other, except rsq_q2-01 4.32 -> 4.11 at 0.6
    NHC_MIN_LAT_MPS2 = 0.3
    #: a mounting yaw off by ``e`` reads ``e * a_lat`` of the lateral force as forward, one-signed
    #: through a turn: in turns the speed's prediction gets the variance ``(k sd_yaw a_lat)^2 dt
    #: TURN_CORR_S`` (the mounting's own yaw sd, ``MountingEstimate.yaw_sd_rad``, times
    #: ``YAW_SD_GAIN`` = k), so that a speed reading in a turn corrects the speed rather than
    #: teaching the bias a forward error that is the turn's (real export rsq_q2-01: a bias of
    #: -0.24 m/s² learned in one turn ran the speed from 8 to 35 m/s on the straight after).
    #: The yaw sd assumes one independent sample per second; the first minute's yaw of the five
    #: real Győr exports was off by 0.4-3.4 times it. Front end, speed RMS error against GNSS, m/s,
    #: rsq_q1-00 / q2-00 / q2-01 / q3-01 / test-00: k = 0: 3.03 / 1.54 / 10.23 / 6.94 / 2.15,
    #: 1: 3.02 / 1.33 / 9.96 / 6.70 / 2.14, 2: 2.99 / 1.14 / 9.53 / 6.19 / 2.12, 3: 2.96 / 1.20 /
    #: 9.16 / 5.60 / 2.07; RMS(error / sigma) median 1.38 / 1.15 / 0.94 / 0.84. The simulated
    #: mountings are good to 1° (the floor): 16 car-quick drives 1.17 m/s at every k, 6 car 0.77
    #: -> 0.76, 12 scooter 2.01 -> 1.87 at k = 3
    TURN_CORR_S = 5.0
    YAW_SD_GAIN = 3.0
    #: where the accelerometer clipped (:mod:`strapdown.saturation`) the forward force is off
    #: by an unknown one-signed amount that grows with the share of clipped samples of each
    #: phone axis, as much as that axis points forward (``saturated``): the speed's
    #: prediction gets the variance ``(SAT_FORCE_MPS2 saturated)^2 dt SAT_CORR_S``. A 14 Hz
    #: shake clipped on 18 % of its samples loses 1.6 m/s² of its mean along the clipped axis,
    #: about 9 m/s² per unit share (``tests/test_saturation.py`` measures both); on the
    #: simulated scooter's sidewalk stretches the forward force ran 0.3-0.7 m/s² off for
    #: 10-15 s at a time where 6-13 % of the samples clipped
    SAT_FORCE_MPS2 = 9.0
    SAT_CORR_S = 5.0
    #: A stop the gates let through may still be a car creeping in a queue at 2-4 m/s, as quiet
    #: as a standing one (simulated car drive d014: taken for stops at 3.6 and 2.3 m/s, the
    #: speed then sat at 0 with a 2 cm/s sigma, 186 sigmas off, and stayed 2-3 m/s low until the
    #: next true stop; RMS(error / sigma) 13 on that drive, 0.6 on the others). So at the start
    #: of each stop (a zero-velocity update after ``STOP_EPISODE_GAP_S`` without one) the filter
    #: splits in two, a Gaussian sum (Alspach and Sorenson, "Nonlinear Bayesian estimation using
    #: Gaussian sum approximations", IEEE TAC 17(4), 1972): "stopped", which takes the update,
    #: and "creeping", which does not, weighted by ``STOP_PRIOR`` times the predicted speed's
    #: density at zero against ``1 - STOP_PRIOR`` times a uniform density over the gate's speeds
    #: (a quiet flag says nothing of the speed of a car that creeps). Each later turn speed or
    #: axle echo weighs the two by how well each predicted it; at the next stop the hypotheses
    #: of both that stop merge into one and those that creep into the other (moments matched),
    #: so there are never more than two. A hypothesis under ``STOP_PRUNE`` is dropped. The
    #: speed and sd reported are the mixture's
    STOP_PRIOR = 0.9
    STOP_EPISODE_GAP_S = 2.0
    STOP_PRUNE = 1e-3
    #: the chance that a turn speed or an axle echo is an outlier, as the two hypotheses weigh it
    READING_OUTLIER = 0.05
    #: the range of the readings (speed, m/s; an axle echo's ``v / L``, 1/s) for that outlier
    SPEED_SPAN_MPS = 45.0
    #: how long the detector's false stops last, and true stops, on average, s (the
    #: detector's false runs on the five real exports at 10 Hz low-passed lasted 0.9-2.6 s but
    #: one of 16.6 s; simulated car drive d014's at a crawl 3-4 s)
    FALSE_STOP_MEAN_S = 5.0
    STOP_MEAN_S = 30.0

    def __init__(self, *, initial_speed_sd: float, accel_noise: float = 0.3, bias_walk: float = 2e-3,
                 zupt_sd: float = 0.02, nhc_min_turn_rate: float = 0.12, nhc_sd_rel: float = 0.25,
                 wheelbase_prior: tuple | None = None, yaw_sd: float = 0.0, may_be_at_rest: bool = True,
                 initial_bias: float = 0.0):
        self.yaw_sd = yaw_sd
        if not np.isfinite(initial_bias):
            raise ValueError(f"the initial bias must be finite (got {initial_bias!r})")
        # the state: speed, forward-accelerometer bias and, with a wheelbase prior (the axle
        # echo of :mod:`strapdown.axle_echo` is then read), the wheelbase
        n = 2 if wheelbase_prior is None else 3
        self.x = np.zeros(n)
        self.x[1] = float(initial_bias)     # its sd is INITIAL_BIAS_SD whatever the mean
        self.zupt = False            #: whether the last step applied a zero-velocity update
        self.echo = False            #: whether the last echo reading was applied
        self._recent = deque()       # (dt, forward specific force) over the last STILL_ACCEL_S
        self._older = deque()        # and over the STILL_ACCEL_S before
        self._sums = [0.0, 0.0, 0.0, 0.0]   # dt and dt * force, recent then older
        self.P = np.diag([initial_speed_sd ** 2, self.INITIAL_BIAS_SD ** 2])
        if wheelbase_prior is not None:
            self.x[2] = float(wheelbase_prior[0])
            self.P = np.diag([initial_speed_sd ** 2, self.INITIAL_BIAS_SD ** 2, float(wheelbase_prior[1]) ** 2])
        self.accel_noise, self.bias_walk = accel_noise, bias_walk
        self.nhc_min_turn_rate, self.nhc_sd_rel = nhc_min_turn_rate, nhc_sd_rel
        self._R_z = np.array([[zupt_sd ** 2]])
        self._still_s = 0.0          # how long the stationary flag has been on, s
        self._since_zupt_s = np.inf  # time since the last zero-velocity update, s
        self._alt = None             # the other hypothesis of a stop (weight, x, P): see STOP_PRIOR
        self._u = 0.0                # the speed relative to the start (integrated forward force), m/s
        self._moved = not may_be_at_rest   # whether it ever left STOP_CONFIRM_MOVE_MPS of zero
        #: whether the first zero-velocity update came before the vehicle had moved (None: no
        #: update yet): the drive began at rest
        self.began_at_rest = None
        #: whether a reading has set the speed's level yet (see ``LEVEL_KNOWN_BELOW_SD``)
        self.level_known = bool(initial_speed_sd < self.LEVEL_KNOWN_BELOW_SD)

    @property
    def yaw_sd(self) -> float:
        """The mounting's yaw sd, rad (see ``YAW_SD_GAIN``); 0 for none."""
        return self._yaw_sd

    @yaw_sd.setter
    def yaw_sd(self, value) -> None:
        v = float(value)
        if not (np.isfinite(v) and v >= 0.0):
            raise ValueError(f"the mounting's yaw sd must be finite and >= 0 (got {value!r})")
        self._yaw_sd = v

    @property
    def wheelbase(self) -> tuple | None:
        """(mean, sd) of the wheelbase, m, or None without the axle echo."""
        return None if self.x.size < 3 else (float(self.x[2]), float(np.sqrt(self.P[2, 2])))

    def echo_update(self, autocorr, rate_hz: float, *, quiet: bool = False) -> bool:
        """Read the axle echo from one window's autocorrelation (:class:`strapdown.axle_echo.AxleEcho`)
        and apply it as a measurement of ``speed / wheelbase``; returns whether it was.

        With two hypotheses (see ``STOP_PRIOR``) one reading is taken, in the lags that the
        mixture's speed allows, and each hypothesis is weighed by how well it predicted that
        same reading (and corrected by it where its own gate lets it in).

        ``quiet``: the stationary detector's test passed somewhere in the reading's window
        (before its run-length rule): the vehicle may have stood for part of it. Where the
        speed is unknown the reading is then not taken (:mod:`strapdown.axle_echo`)."""
        from . import axle_echo as ae

        self.echo = False
        if self.x.size < 3 or self.zupt:
            return False
        v, var = self._moments()
        if quiet and var > ae.BROAD_SD_MPS ** 2:
            return False
        L, sd_l = float(self.x[2]), float(np.sqrt(self.P[2, 2]))
        f = ae.echo_reading(autocorr, rate_hz, v, float(np.sqrt(var)), L, sd_l)
        if f is None:
            return False
        x, P, lik, used = _echo_correct(self.x, self.P, f)
        if self._alt is None:
            if not used:
                return False
            self.x, self.P = x, P
        else:
            w, xa, pa = self._alt
            xa, pa, lik_a, used_a = _echo_correct(xa, pa, f)
            if not (used or used_a):
                return False
            self.x, self.P = x, P
            self._reweigh(w, xa, pa, lik, lik_a, self.SPEED_SPAN_MPS / L, 1.0 / max(1.0, ae.OVERLAP))
        self.echo = self.level_known = True
        return True

    def _moments(self, i: int = 0) -> tuple[float, float]:
        """State ``i``'s mean and variance over the hypotheses (see ``STOP_PRIOR``): 0 the
        speed, 1 the bias."""
        v, p = float(self.x[i]), float(self.P[i, i])
        if self._alt is None:
            return v, p
        w, xa, pa = self._alt
        va = float(xa[i])
        m = (1.0 - w) * v + w * va
        return m, (1.0 - w) * (p + (v - m) ** 2) + w * (float(pa[i, i]) + (va - m) ** 2)

    @property
    def speed(self) -> float:
        """The speed, m/s (the hypotheses' mean, held at zero or above)."""
        return max(self._moments()[0], 0.0)

    @property
    def bias(self) -> float:
        """The forward-accelerometer bias, m/s² (the hypotheses' mean)."""
        return self._moments(1)[0]

    @property
    def bias_sd(self) -> float:
        """Its sd, m/s² (over the hypotheses)."""
        return float(np.sqrt(self._moments(1)[1]))

    def _push_force(self, dt: float, f: float) -> None:
        """Keep the forward specific force of the last two ``STILL_ACCEL_S`` spans."""
        # (plain floats: this runs at every decimated sample)
        rs, rf, os_, of = self._sums
        self._recent.append((dt, f))
        rs, rf = rs + dt, rf + dt * f
        lim = self.STILL_ACCEL_S
        while self._recent and rs - self._recent[0][0] >= lim:
            d0, f0 = self._recent.popleft()
            rs, rf = rs - d0, rf - d0 * f0
            self._older.append((d0, f0))
            os_, of = os_ + d0, of + d0 * f0
        while self._older and os_ - self._older[0][0] >= lim:
            d0, f0 = self._older.popleft()
            os_, of = os_ - d0, of - d0 * f0
        self._sums = [rs, rf, os_, of]

    @property
    def speed_sd(self) -> float:
        return float(np.sqrt(self._moments()[1]))

    def step(self, dt: float, a_fwd_prev: float, stationary: bool, a_lat: float, yaw_rate: float,
             saturated: float = 0.0):
        """Predict over ``dt`` with the previous forward specific force, then apply the
        zero-velocity update or the non-holonomic speed; returns (speed, its sd).
        ``saturated``: the low-passed share of the force's samples at the accelerometer's
        full scale, each phone axis weighted by its part of the forward axis
        (:func:`strapdown.saturation.forward_share`; 0 to sqrt(3); see ``SAT_FORCE_MPS2``)."""
        # a mounting yaw off by e reads e * a_lat of the lateral force as forward: where the
        # lateral force is large (turns) the speed's prediction is that much less certain,
        # one-signed over the turn (a_lat as the turn speed reads it: the level force of a
        # vehicle that leans)
        q_v = self.accel_noise ** 2 * dt + (self.YAW_SD_GAIN * self.yaw_sd * a_lat) ** 2 * dt * self.TURN_CORR_S
        if saturated > 0:
            q_v += (self.SAT_FORCE_MPS2 * saturated) ** 2 * dt * self.SAT_CORR_S
        q_b = self.bias_walk ** 2 * dt
        self.x, self.P = _predict(self.x, self.P, dt, a_fwd_prev * dt, q_v, q_b)
        if self._alt is not None:
            w, xa, pa = self._alt
            self._alt = (w, *_predict(xa, pa, dt, a_fwd_prev * dt, q_v, q_b))
        v, var = self._moments()
        gate = max(self.ZUPT_GATE_MPS, min(self.ZUPT_GATE_SIGMA * np.sqrt(var), self.ZUPT_GATE_MAX_MPS))
        self._push_force(dt, a_fwd_prev)
        rs, rf, os_, of = self._sums
        steady = os_ < 0.5 * self.STILL_ACCEL_S or \
            abs(rf / max(rs, 1e-9) - of / max(os_, 1e-9)) <= self.STILL_ACCEL_MPS2
        self._still_s = self._still_s + dt if stationary else 0.0
        if not self._moved:
            self._u += (a_fwd_prev - float(self.x[1])) * dt
            self._moved = abs(self._u) > self.STOP_CONFIRM_MOVE_MPS
        # (after a zero-velocity update the sigma is centimetres: a stop goes on being believed)
        believed = (not self._moved or var <= self.CONFIRM_ABOVE_SD_MPS ** 2
                    or self._still_s >= self.STOP_CONFIRM_S - 0.5 * dt)
        self.zupt = bool(stationary and steady and v <= gate and believed)
        if self.zupt and self.began_at_rest is None:
            self.began_at_rest = not self._moved
        r_z = self._R_z[0, 0]
        if self.zupt:
            self.level_known = True
            if self._since_zupt_s > self.STOP_EPISODE_GAP_S and var <= self.CONFIRM_ABOVE_SD_MPS ** 2:
                # (where the speed is unknown the stop waited for STOP_CONFIRM_S instead)
                self._split_at_stop(gate, r_z)
            else:
                self.x, self.P, _ = _correct_speed(self.x, self.P, 0.0, r_z)
                self._stop_goes_on(dt)
            self._since_zupt_s = 0.0
        else:
            self._since_zupt_s += dt
            if abs(yaw_rate) > self.nhc_min_turn_rate and abs(a_lat) >= self.NHC_MIN_LAT_MPS2:
                v_meas = a_lat / yaw_rate
                if v_meas > 0:
                    # the variance follows each hypothesis's predicted speed: weighting by the
                    # noisy measurement itself would favour low readings and bias speed down;
                    # and it is inflated by the samples per NHC_CORR_S: successive readings
                    # share their error (lateral bias, mounting, the turn's own dynamics), and
                    # taken as independent at 20 Hz they made the filter sure of a wrong speed
                    infl = max(1.0, self.NHC_CORR_S / dt)
                    # (the two hypotheses weigh each reading by its own variance, to the power
                    # 1 / infl: the readings of NHC_CORR_S count as one)
                    r = (self.nhc_sd_rel * max(float(self.x[0]), 1.0)) ** 2 + 0.5 ** 2
                    self.x, self.P, lik = _correct_speed(self.x, self.P, v_meas, r * infl, r)
                    self.level_known = True
                    if self._alt is not None:
                        w, xa, pa = self._alt
                        ra = (self.nhc_sd_rel * max(float(xa[0]), 1.0)) ** 2 + 0.5 ** 2
                        xa, pa, lik_a = _correct_speed(xa, pa, v_meas, ra * infl, ra)
                        self._reweigh(w, xa, pa, lik, lik_a, self.SPEED_SPAN_MPS, 1.0 / infl)
        # Where a reading has set the speed's level, a mean below zero is what the force
        # says of the bias (the vehicle does not reverse): the state keeps it, and only the
        # speed reported is held at zero. Clamping the state had hidden the drift from the
        # next reading's correction of the bias (real export rsq_q3-01, which cruises at
        # 9-10 m/s: the speed drifted to zero in 40 s, a turn at 70 s set it again, and it
        # drifted to 2.5 m/s in the next 35 s; now it holds 8.6-11 m/s: front end distance
        # 0.43 -> 0.55 of the GNSS distance, python -m fusion.benchmark real-dr). Before that
        # the speed is a guess from 0 m/s, held at zero (``LEVEL_KNOWN_BELOW_SD``): a turn's
        # speed then says mostly that the guess was wrong, not that the force is biased
        if not self.level_known:
            self.x = _nonneg(self.x)
            if self._alt is not None:
                w, xa, pa = self._alt
                self._alt = (w, _nonneg(xa), pa)
        m, var = self._moments()
        return max(m, 0.0), float(np.sqrt(var))

    def _split_at_stop(self, gate: float, r_z: float) -> None:
        """The first zero-velocity update of a stop: each hypothesis splits into one that
        stopped and one that creeps; the stopped ones merge, and so do the creeping ones (see
        ``STOP_PRIOR``)."""
        hyps = [(1.0 - (self._alt[0] if self._alt else 0.0), self.x, self.P)]
        if self._alt is not None:
            hyps.append(self._alt)
        stopped, creeping = [], []
        for w, x, P in hyps:
            x_s, P_s, lik = _correct_speed(x, P, 0.0, r_z)
            # the predicted speed's own sd may be too small (a dead reckoning that drifted):
            # its density at zero has the outlier floor of any reading, so that a stop after
            # an overconfident prediction is not taken for a crawl with certainty
            lik = (1.0 - self.READING_OUTLIER) * lik + self.READING_OUTLIER / gate
            stopped.append((w * self.STOP_PRIOR * lik, x_s, P_s))
            # creeping: the speeds up to the gate (a false flag is a slow car's), uniform there
            x_c, P_c, mass = _truncate_speed(x, P, 0.0, gate)
            if mass > 0:
                creeping.append((w * (1.0 - self.STOP_PRIOR) * mass / gate, x_c, P_c))
        # (ws > 0: the outlier floor keeps every stopped hypothesis's weight above zero)
        ws, wc = sum(h[0] for h in stopped), sum(h[0] for h in creeping)
        self.x, self.P = _merge(stopped)
        w_alt = wc / (ws + wc)
        if w_alt >= self.STOP_PRUNE:
            self._set_alt(w_alt, *_merge(creeping))
        else:
            self._alt = None

    def _stop_goes_on(self, dt: float) -> None:
        """Another ``dt`` of a stop: a false flag rarely lasts (``FALSE_STOP_MEAN_S``), a stop
        does (``STOP_MEAN_S``), so the creeping hypothesis loses weight the longer it lasts;
        and its speed stays a crawl's (no flag is believed above ``ZUPT_GATE_MAX_MPS``; a
        tighter bound, taken again at each sample, would pull a Gaussian's mean into it)."""
        if self._alt is None:
            return
        w, xa, pa = self._alt
        xa, pa, _ = _truncate_speed(xa, pa, 0.0, self.ZUPT_GATE_MAX_MPS)
        k = np.exp(-dt / self.FALSE_STOP_MEAN_S + dt / self.STOP_MEAN_S)
        self._set_alt(w * k / (w * k + 1.0 - w), xa, pa)

    def _reweigh(self, w: float, xa, pa, lik: float, lik_a: float, span: float, power: float) -> None:
        """The hypotheses after a reading: the other one ``(xa, pa)``, and their weights by
        how well each predicted it (``lik``: the main one's likelihood; 0 where its gate
        refused the reading). A reading may be an outlier (``READING_OUTLIER``, uniform over
        ``span``, the readings' range), so that no one reading decides alone; and readings
        that share their error count ``power`` each (one over the readings per independent
        one, as their variance was inflated)."""
        floor = self.READING_OUTLIER / span
        lik = ((1.0 - self.READING_OUTLIER) * lik + floor) ** power
        lik_a = ((1.0 - self.READING_OUTLIER) * lik_a + floor) ** power
        num = w * lik_a
        den = num + (1.0 - w) * lik
        self._set_alt(num / den if den > 0 else w, xa, pa)

    def _set_alt(self, w: float, xa, pa) -> None:
        """The other hypothesis, of weight ``w``: dropped under ``STOP_PRUNE``, and all that is
        left (the main one) over ``1 - STOP_PRUNE``."""
        if w < self.STOP_PRUNE:
            self._alt = None
        elif w > 1.0 - self.STOP_PRUNE:
            self.x, self.P, self._alt = xa, pa, None
        else:
            self._alt = (w, xa, pa)


def _predict(x, P, dt: float, du: float, q_v: float, q_b: float):
    """``v <- v - b dt + du``, the bias a random walk: process noise ``q_v`` and ``q_b``;
    returns the predicted (x, P)."""
    if x.size == 2:
        # the two-state filter in plain floats (it runs at every decimated sample): the
        # same products as :func:`strapdown.kalman.predict`'s F P F' + Q
        (v, b), ((p00, p01), (p10, p11)) = x, P
        a00, a01 = p00 - dt * p10, p01 - dt * p11      # F P
        return (np.array([v - dt * b + du, b]),
                np.array([[a00 - dt * a01 + q_v, a01], [p10 - dt * p11, p11 + q_b]]))
    n = x.size
    F = np.eye(n)
    F[0, 1] = -dt
    Q = np.zeros((n, n))
    Q[0, 0], Q[1, 1] = q_v, q_b
    u = np.zeros(n)
    u[0] = du
    return predict(x, P, F, Q, u=u)


def _correct_speed(x, P, z: float, r: float, r_lik: float | None = None):
    """A reading ``z`` of the speed with variance ``r`` (the Joseph form, as
    :func:`strapdown.kalman.correct`); returns (x, P, the reading's likelihood under the
    prediction, with the reading's variance ``r_lik``: ``r`` where None)."""
    s = float(P[0, 0]) + r
    y = z - float(x[0])
    s_l = s if r_lik is None else float(P[0, 0]) + r_lik
    lik = float(np.exp(-0.5 * y * y / s_l) / np.sqrt(2.0 * np.pi * s_l))
    if x.size == 2:
        (v, b), ((p00, p01), (p10, p11)) = x, P
        k0, k1 = p00 / s, p10 / s
        # (I - K H) P (I - K H)' + K r K' with H = (1, 0)
        a00, a01, a10, a11 = (1.0 - k0) * p00, (1.0 - k0) * p01, p10 - k1 * p00, p11 - k1 * p01
        return (np.array([v + k0 * y, b + k1 * y]),
                np.array([[a00 * (1.0 - k0) + k0 * r * k0, -a00 * k1 + a01 + k0 * r * k1],
                          [a10 * (1.0 - k0) + k1 * r * k0, -a10 * k1 + a11 + k1 * r * k1]]), lik)
    H = np.eye(1, x.size)
    xn, Pn, _, _ = correct(x, P, [z], H, np.array([[r]]))
    return xn, Pn, lik


def _truncate_speed(x, P, lo: float, hi: float):
    """The Gaussian (x, P) given that its speed lies in [lo, hi]: the moments of the
    truncated normal for the speed, carried to the other states through their covariance
    with it; returns (x, P, the prior's mass in [lo, hi])."""
    mu, var = float(x[0]), float(P[0, 0])
    sd = np.sqrt(var)
    a, b = (lo - mu) / sd, (hi - mu) / sd
    mass = float(ndtr(b) - ndtr(a))
    if not mass > 1e-12:
        return x, P, 0.0
    pa, pb = np.exp(-0.5 * a * a) / np.sqrt(2 * np.pi), np.exp(-0.5 * b * b) / np.sqrt(2 * np.pi)
    d = (pa - pb) / mass
    m = mu + sd * d
    v = var * max(1.0 + (a * pa - b * pb) / mass - d * d, 1e-6)
    k = P[:, 0] / var
    return x + k * (m - mu), P - np.outer(k, k) * (var - v), mass


def _merge(hyps):
    """One Gaussian with the moments of the mixture ``[(weight, x, P), ...]``."""
    w = np.array([h[0] for h in hyps], float)
    w = w / w.sum()
    xs = np.array([h[1] for h in hyps])
    m = w @ xs
    P = sum(wi * (h[2] + np.outer(h[1] - m, h[1] - m)) for wi, h in zip(w, hyps))
    return m, P


def _echo_correct(x, P, f: float):
    """The axle echo's reading ``f`` (``v / L``, 1/s) applied to one hypothesis: (x, P, the
    reading's likelihood under its prediction, whether its gate let the reading in; x and P
    unchanged where it did not)."""
    from . import axle_echo as ae

    v, L = float(x[0]), float(x[2])
    # h(x) = v / L, linearised about the prediction (an extended Kalman step); where the
    # speed is unknown the prediction is far off, so the step starts from the reading
    # itself: v0 = f L (the wheelbase's prior gives the scale)
    broad = np.sqrt(P[0, 0]) > ae.BROAD_SD_MPS
    # (a hypothesis whose state lies below zero, or at a crawl, is linearised at the
    # slowest speed the echo reads: at v0 <= 0 the noise would vanish and the wheelbase's
    # term change sign)
    v0 = f * L if broad else max(v, ae.MIN_SPEED_MPS)
    H = np.array([[1.0 / L, 0.0, -v0 / L ** 2]])
    # the noise follows the prediction h(x_lin), not the reading: weighting by the reading
    # would favour low ones (as for the turn speed above)
    r = (ae.REL_SD * v0 / L) ** 2 * ae.OVERLAP
    # with h linearised at v0: z - h(v0) + H x0 is the reading of H x
    z = f - v0 / L + H[0] @ np.array([v0, x[1], L])
    y = z - float(H[0] @ x)
    S = float(H[0] @ P @ H[0]) + r
    # (the likelihood with one reading's own variance: the hypotheses weigh it to the power
    # 1 / OVERLAP, as the overlapping windows' readings share their error)
    s_l = float(H[0] @ P @ H[0]) + r / ae.OVERLAP
    lik = float(np.exp(-0.5 * y * y / s_l) / np.sqrt(2.0 * np.pi * s_l))
    if not broad and y * y > ae.GATE_SIGMA ** 2 * S:
        return x, P, lik, False
    x, P, _, _ = correct(x, P, [z], H, np.array([[r]]))
    return x, P, lik, True


def _nonneg(x):
    """``x`` with its speed kept non-negative (the vehicle drives forward along the route)."""
    if x[0] >= 0:
        return x
    x = x.copy()
    x[0] = 0.0
    return x
