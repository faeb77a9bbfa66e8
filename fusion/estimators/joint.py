"""One joint causal filter over position along the route and speed.

The state is discrete in both: position cells of ``cell_m`` (10 m by default, 5 m where
:meth:`fusion.RoutePositioner.tune` chooses it; at most a segment / 8) along the route, and speed bins of ``speed_step_mps`` from 0 to
``speed_max_mps``. The belief ``b[i, j] = P(cell i, speed bin j | evidence so far)`` is a
grid filter (a point-mass filter; Bucy and Senne 1971, Bergman 1999 for terrain
navigation). A grid was chosen over a Gaussian speed per cell (a Rao-Blackwellised
filter) because the evidence is far from Gaussian in both dimensions: a segmentor's
likelihood is a step function of position with several modes, and the dead-reckoned
speed has outliers and stops. A grid carries any shape, its cost is known in advance,
and its recursion is exact for the model below.

Model, one 2 s window every ``dt`` seconds (the windows' stride):

- speed: ``v' = v + w``, ``w ~ (1 - p) N(0, (accel_sd dt)²) + p N(0, (accel_tail_sd dt)²)``
  (a stiff walk for cruising, a wide part ``p`` for hard accelerations and stops:
  ``JointFilterConfig.accel_*``; :mod:`fusion.estimators.joint_speed`), truncated at 0 and at the largest bin (a banded matrix over
  the speed bins). Where the dead reckoning runs on from one window to the next (it did
  not begin again: ``fusion.fuser.CONTROL_RESTART_SD_MPS``), its change ``du`` over the step is a control
  input: ``v' = v + du + w`` with ``w ~ (1 - p) [(1 - q) N(0, c²) + q N(0, (control_wide_sd
  dt)²)] + p N(0, (accel_tail_sd dt)²)``, ``c² = (control_sd dt)² + e²``
  (``JointFilterConfig.control_*``; ``e²`` the variance the dead reckoning's sd lost over
  the step, the size of a correction of its level rather than motion: a turn's speed
  reading, a stop; the speed moved by ``du`` first, split between the two nearest bins, a
  matrix over the speed bins folded into the walk's). The dead reckoning's error is a slow drift: its changes are good where its
  level is not, and the window's speed then corrects the level alone; without the control
  the filter's speed trailed every braking and acceleration (the config's docstring has
  the figures). Where the route's speed profile is known (learned from the training
  drives' labels), the speed also reverts towards it, as far as the window's dead reckoning
  does not know its speed (:func:`pull_weight`, which scales ``rate``),
  ``v'' = v' + g (v_profile(s) - v') = (1 - g) v' + g v_profile(s)`` with
  ``g = w (1 - exp(-rate dt))`` (``w`` the pull's weight): a contraction by ``1 - g``, the
  same in every cell (a matrix over the speed bins, folded into the speed step's), then a
  translation by
  ``g v_profile(s)``, the cell's own, each split linearly between the two nearest bins
  (what passes the top bin stays there). The two splits add at most half a bin² of
  variance where one split of the pulled speed added a quarter (the speed step's own is
  ``(1 - p) (accel_sd dt)² + p (accel_tail_sd dt)²``, 2.05 bin² at the defaults, 2 s and
  1 m/s bins); the contraction is what lets
  every cell share one matrix product;
- position: ``s' = s + v' dt``, ``v'`` the mean speed over the step (what the window
  speeds are: the dead reckoning's mean from the last window's centre to this one's,
  :mod:`fusion.frontend`): the mass of every speed bin moves forward by
  ``v' dt / cell_m`` cells, split linearly between the two nearest cells (a banded
  shift, never a dense matrix), so that the time spent in a segment follows the distance
  travelled in it. The split adds ``f (1 - f) cell_m²`` of variance per window (``f`` the
  fractional shift; at most a quarter of a cell squared) that the model does not have:
  numerical diffusion, which no positive two-cell split avoids, and finer cells reduce
  (why :meth:`fusion.RoutePositioner.tune` also tries 5 m cells); mass that moves past the route's end leaves (a vehicle can stay at the
  end only by stopping there, so "parked at the end" is not a free hypothesis for a
  vehicle the dead reckoning sees moving);
- relocation: with probability ``relocate_prob`` per window the vehicle is anywhere
  (recovery from a wrong belief or a gap);
- off the route: a second layer of the same grid, ``o[i, j]``, holds "off the route,
  alongside cell i, at speed j" (a detour, a car park, a parallel street). It moves with
  the same motion model (without the route's speed profile), and it hears no position
  evidence: its segment likelihood is the segmentor's mean over the segments, its cell
  likelihood is 1. Each window the vehicle leaves the route with ``leave_prob`` and comes
  back, where its shadow is, with ``join_prob``::

      b' = R((1 - leave) K_on b + join K_off o),     o' = leave K_on b + (1 - join) K_off o

  (``R`` the relocation, which acts on the route's layer only)

  The chance of being on the route is ``sum(b) / (sum(b) + sum(o))``. The layer hears no
  position evidence, so its position stays smooth: it lives on cells of up to
  :data:`OFF_ROUTE_CELL_M` (40 m: 4 cells of 10 m, 8 of 5 m, fewer where they do not divide
  the route's cells; a leaving cell's mass goes to its coarse cell, a joining coarse cell's
  mass is spread evenly over its fine ones), a quarter of the cost or less. For it to mean
  anything, the cell likelihood must be a ratio against "off the route" (what the
  road-profile match gives: :meth:`fusion.vibration_map.ProfileMatcher.likelihood`): a
  segmentor's output alone, being relative to the route's own segments, can only say
  that the evidence disagrees with where the belief was, not that it comes from another
  road. ``leave_prob = 0`` drops the layer (and halves the cost);
- evidence, each once per window, multiplied in:

  * the segmentor: ``(p_k / prior_k)`` normalised, floored with ``emission_floor`` of the
    uniform and tempered by ``emission_power`` (:func:`fusion.estimators.hmm.emission_likelihood`),
    the same for every cell of segment ``k``. It is evidence of the road only while the
    vehicle moves: a standing car shakes with its engine, the same all along the route, and
    a segmentor trained on drives that start standing calls every stop the first segment.
    So the likelihood depends on the speed state too, ``l_k^w(v) m^(1 - w(v))`` with
    ``w(v) = min(1, (v / still_speed_mps)²)`` and ``m`` the mean of ``l`` over the segments
    (what the off-route layer hears: no word on where): none at a standstill, all of it
    from ``still_speed_mps`` up (a 2 s window at 3 m/s covers 6 m of road). The square
    (a choice, not a fit) makes a car creeping at 1 m/s count a ninth: with a linear ramp, the
    1 and 2 m/s bins heard a third and two thirds of thirty confident "segment 0" windows in a
    row, enough to move a stopped car's belief there (tried on the scenario of
    ``tests/test_joint_filter.py``). A side effect: the evidence is not neutral about speed.
    Where the segmentor agrees with the belief, the faster states gain, so a car crawling at
    1 m/s for minutes is believed faster than it is (a helper's toy run: 2.1 m/s, +32 m after
    150 windows); where it disagrees, a stop explains it away. One weight per window, the
    mean of ``w`` over the speed given the belief and the window's dead-reckoned speed, has
    no such bias; tried on the saved models of ``python -m fusion.pipeline`` (commit 6a5e281,
    mean error, m, per state / per window): ``car`` test drives 7.0 / 7.0 (max 70.5 / 84.5),
    the scooter's test drives 29.4 / 25.7 but its validation drives 36.9 / 45.2, so not kept;
  * the dead-reckoned speed ``z``, sd ``r``: ``(1 - eps) N(z; v_j, r² + floor² + step² / 12) + eps / v_max``
    (a heavy tail: a wrong stop or a bad mounting must not break the filter; ``step² / 12``
    the bins' own rounding, so that a reading between two bins with a sub-bin sd is heard),
    none where the dead reckoning does not know the speed (``fusion.fuser``);
  * optionally, a likelihood per cell: the road-profile match of :mod:`fusion.vibration_map`,
    a ratio against the same evidence off the route.

The recursion is scaled (the belief is renormalised at every step, its log normaliser
kept), so that 10^5 windows do not underflow; each likelihood is divided by its largest
value before it is multiplied in (the scales go to the log normaliser). Evidence that is NaN
is an error naming the window. The beliefs are stored speed-major
(:mod:`fusion.estimators.joint_kernels`), in double precision, or in single precision on
grids too large for a core's cache (``JointFilterConfig.precision``: the step of 10^4 cells
of 46 speeds 2.8 -> 1.6 ms, and the read-outs within 1e-4 m of double's on a test drive).

Smoothing runs forward-backward on the same model (:mod:`fusion.estimators.joint_smoother`);
a fixed lag of K windows is the same recursion over the last K windows only.

What a window reports (position, sd, quantiles, modes: :mod:`fusion.estimators.joint_readout`)
is of the two layers together: where along the route the vehicle is, or what it is beside;
``on_route_prob`` says which.
"""
from __future__ import annotations

import contextlib
from typing import NamedTuple

import numpy as np

from .joint_config import MAX_STATES, JointFilterConfig, JointGrid
from .joint_kernels import _gather_shift, _marginals, _shift_finish, _weigh_marginals, _weigh_off, translation_stencil
from .joint_readout import JointEstimate, estimate_from_marginals
from .joint_smoother import smoothed_beliefs
from .joint_speed import CONTROL_EXTRA_STEP_MPS, PULL_LEVELS, contraction, pull_weight, speed_shift, speed_step, speed_transition

__all__ = ["JointFilterConfig", "JointGrid", "JointFilter", "JointEstimate", "speed_transition", "pull_weight",
           "MAX_STATES"]

#: with ``start='start'`` and no start learned, a drive begins anywhere in the route's first
#: this many metres alike
START_FLAT_M = 20.0

#: the off-route layer's cells: the most fine cells (at most ``OFF_ROUTE_MAX_CELLS``) that span
#: at most ``OFF_ROUTE_CELL_M`` and divide the route's cells (so a route whose cell count
#: has no such divisor gets finer off-route cells, down to one fine cell). A size in metres,
#: not in fine cells: the layer hears no position evidence, and its shadow of the route should
#: not sharpen with the route's cells. With 4 fine cells whatever their size, the 5 m cells of
#: the simulated car made 20 m off-route cells, and its six detours (``python -m
#: fusion.benchmark recovery --scenario car``, commit c1eef09) were back on the route in 23-43
#: windows instead of 20-32, the smoothed on-route chance's ROC area 0.92 instead of 0.98; with
#: 40 m (8 cells of 4.9 m), 20-32 and 0.98 again
OFF_ROUTE_MAX_CELLS = 8
OFF_ROUTE_CELL_M = 40.0

#: in single precision, a window whose evidence leaves less mass than this is normalised at
#: once (the likelihoods are at most 1: a mass of 1e-6 keeps states of 1e-30 of it normal)
SINGLE_NORMALISE_BELOW = 1e-6

#: below this many multiply-adds a speed step's product runs on one BLAS thread
ONE_THREAD_BELOW = 5_000_000
_BLAS = None        # the threadpoolctl controller, made at the first use


def _one_blas_thread(n_rows: int, n_speeds: int):
    """A context in which BLAS runs on one thread (:mod:`threadpoolctl`) for a product of
    ``n_rows x n_speeds`` by ``n_speeds x n_speeds`` below :data:`ONE_THREAD_BELOW` multiply-adds
    (a no-op above). The car route's speed step is a product too small for threads: 600 x 46 by
    46 x 46 took 0.6 ms with OpenBLAS's two threads and 0.09 ms with one (AMD EPYC, 2 cores;
    1.07 ms when the process is pinned to one core, as the filter-speed benchmark does); 10^4 x
    46, 1.7 ms either way. Entering the context costs about 20 us."""
    global _BLAS
    if n_rows * n_speeds * n_speeds >= ONE_THREAD_BELOW:
        return contextlib.nullcontext()
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


class JointFilter:
    """The grid filter of the module docstring, one window at a time.

    Parameters
    ----------
    grid : JointGrid
    cfg : JointFilterConfig
    start : {'start', 'uniform'}
        Where the drive begins: at the route's start (its first 20 m alike, or
        ``start_position_pmf``), or anywhere.
    speed_profile_mps : ndarray, shape (n_cells,), optional
        The route's typical speed at each cell (learned from the training drives); the
        speed is then pulled towards it at ``cfg.profile_rate_per_s`` times each step's
        ``pull_weight`` (:meth:`predict`; NaN: no pull there).
    start_position_pmf : ndarray, shape (n_cells,), optional
        Where along the route the drive begins, before any evidence (with ``start='start'``:
        where the training drives began, :meth:`fusion.speed_profile.SpeedProfile.start_position_pmf`).
        Without it, the route's first 20 m alike.
    start_speed_pmf : ndarray, shape (n_speeds,), optional
        The speed before any evidence, over the speed bins (with ``start='start'``: the
        training drives' at the route's start, :meth:`fusion.speed_profile.SpeedProfile.start_speed_pmf`).
        Without it, any speed up to 30 m/s alike (a drive may begin moving).
    keep_history : bool
        Keep every window's filtered belief (as float32) and evidence, for
        :meth:`smoothed` and :meth:`fixed_lag`.
    """

    def __init__(self, grid: JointGrid, cfg: JointFilterConfig, *, start: str = "start",
                 speed_profile_mps=None, start_speed_pmf=None, start_position_pmf=None,
                 keep_history: bool = False):
        self.grid, self.cfg = grid, cfg
        nc, nv = grid.centres_m.size, grid.speeds_mps.size
        b = np.zeros((nc, nv))
        if start == "start" and start_position_pmf is not None:
            pos = np.asarray(start_position_pmf, float)
            if pos.shape != (nc,) or not np.all(np.isfinite(pos)) or np.any(pos < 0) or not pos.sum() > 0:
                raise ValueError(f"the start's position distribution must be {nc} finite values >= 0, not all 0 "
                                 f"(got shape {pos.shape})")
            b[:, :] = pos[:, None]
        elif start == "start":
            k = max(1, int(np.ceil(START_FLAT_M / grid.cell_m)))
            b[:k, :] = 1.0
        elif start_position_pmf is not None:
            raise ValueError("a start's position distribution goes with start='start'")
        elif start == "uniform":
            b[:, :] = 1.0
        else:
            raise ValueError(f"start must be 'start' or 'uniform' (got {start!r})")
        # speed before any evidence: anything up to 30 m/s (a drive may begin moving), or
        # what the training drives did there
        if start_speed_pmf is None:
            b[:, grid.speeds_mps > 30.0] = 0.0
        else:
            if start != "start":
                raise ValueError("a start's speed distribution goes with start='start' (the route's first cells)")
            pmf = np.asarray(start_speed_pmf, float)
            if pmf.shape != (nv,) or not np.all(np.isfinite(pmf)) or np.any(pmf < 0) or not pmf.sum() > 0:
                raise ValueError(f"the start's speed distribution must be {nv} finite values >= 0, not all 0 "
                                 f"(got shape {pmf.shape})")
            b *= pmf[None, :]
        # the beliefs live in arrays the filter owns and reuses (two per layer, used in
        # turn, and the speed step's scratch): a fresh 3.7 MB array per step costs more in
        # page faults than the step's arithmetic. They are stored speed-major, shape
        # (n_speeds, n_cells) (joint_kernels: every pass runs over contiguous rows); ``belief``
        # and ``off`` show them as (cell, speed). Their mass is held unnormalised between a
        # window's evidence and the next prediction (``_scale`` is the pending factor):
        # reading ``belief`` or ``off`` normalises it
        self.dtype = dt = np.dtype(cfg.working_dtype(nc * nv))
        self._buf = (np.empty((nv, nc), dt), np.empty((nv, nc), dt))
        self._bt = np.empty((nv, nc), dt)
        self._over, self._tmp = np.empty(nc, dt), np.empty(nc, dt)
        self._no_off, self._no_cells, self._no_W = _NO_OFF.astype(dt), _NO_CELLS.astype(dt), np.zeros((0, 0), dt)
        self._b = self._buf[0]
        self._b[:] = (b / b.sum()).T
        self._scale = 1.0
        self._marg = None          # the last update's marginals (m, v, on, off), for estimate()
        # the off-route layer (module docstring): empty at the start, filled by leave_prob;
        # on cells of about OFF_ROUTE_CELL_M (it hears no position evidence, so its position
        # is smooth, and a coarser grid costs less)
        self.off_factor = next(f for f in range(OFF_ROUTE_MAX_CELLS, 0, -1)
                               if nc % f == 0 and (f == 1 or f * grid.cell_m <= OFF_ROUTE_CELL_M + 1e-9))
        nco = nc // self.off_factor
        if cfg.leave_prob > 0:
            self._off_buf = (np.zeros((nv, nco), dt), np.zeros((nv, nco), dt))
            self._off_bt, self._off_moved = np.empty((nv, nco), dt), np.empty((nv, nco), dt)
            self._off_tmp = np.empty(nco, dt)
            self._off = self._off_buf[0]
        else:
            self._off = None
        self.log_evidence = 0.0
        self._motion_cache: dict = {}
        self._speed_cache: dict = {}
        self.history = [] if keep_history else None
        self._motions = []         # the steps predicted since the last update (for the smoother)
        # the weight of the segmentor's evidence in each speed bin (module docstring); the
        # bins below still_speed_mps come first
        w = np.ones(nv) if cfg.still_speed_mps <= 0 else np.clip(grid.speeds_mps / cfg.still_speed_mps, 0.0, 1.0) ** 2
        self._n_low = int(np.count_nonzero(w < 1.0))
        self._w_low = w[:self._n_low]
        self.profile_bins = None
        if speed_profile_mps is not None:
            prof = np.asarray(speed_profile_mps, float)
            if prof.shape != (nc,):
                raise ValueError(f"the speed profile has shape {prof.shape}, expected one speed per cell ({nc},)")
            self.profile_bins = np.clip(prof, 0.0, grid.speeds_mps[-1]) / cfg.speed_step_mps

    # ------------------------------------------------------------------ the beliefs
    def _normalise(self) -> None:
        if self._scale != 1.0:
            self._b *= self._scale
            if self._off is not None:
                self._off *= self._scale
            self._scale = 1.0

    @property
    def belief(self) -> np.ndarray:
        """The route's layer, shape (n_cells, n_speeds) (a view of the speed-major array the
        filter keeps). The filter reuses its arrays: a later step overwrites this one, so copy
        what is to be kept. It may be edited in place (the marginals the last update kept for
        :meth:`estimate` are then dropped)."""
        self._normalise()
        self._marg = None
        return self._b.T

    @belief.setter
    def belief(self, value) -> None:
        b = np.asarray(value, dtype=float)
        if b.shape != self._b.T.shape:
            raise ValueError(f"the belief must have shape {self._b.T.shape} (got {b.shape})")
        self._normalise()
        self._b[...] = b.T      # into the filter's own array (a new one would break the buffers' turns)
        self._marg = None

    @property
    def off(self) -> np.ndarray | None:
        """The off-route layer, shape (n_cells / off_factor, n_speeds), or None without one
        (reused, and editable, as :attr:`belief` is)."""
        self._normalise()
        self._marg = None
        return None if self._off is None else self._off.T

    @off.setter
    def off(self, value) -> None:
        if self._off is None:
            raise ValueError("this filter has no off-route layer (JointFilterConfig.leave_prob = 0)")
        o = np.asarray(value, dtype=float)
        if o.shape != self._off.T.shape:
            raise ValueError(f"the off-route layer must have shape {self._off.T.shape} (got {o.shape})")
        self._normalise()
        self._off[...] = o.T
        self._marg = None

    @staticmethod
    def _other(pair, a):
        return pair[1] if a is pair[0] else pair[0]

    # ------------------------------------------------------------------ the recursion
    def _motion(self, dt: float, pull_weight: float = 1.0, dv: float | None = None,
                dv_sd: float = 0.0) -> "_Motion":
        """The motion model of a step of ``dt`` with the profile's pull weighted by
        ``pull_weight`` (cached per ``dt`` and weight, the weight rounded to
        1 / :data:`PULL_LEVELS`), and the speed moved by ``dv`` first (not cached), the
        control's walk widened by ``dv_sd`` (rounded to :data:`CONTROL_EXTRA_STEP_MPS`)."""
        control = dv is not None and self.cfg.control_sd_mps2 > 0
        if control:
            mo = self._cached_motion(dt, pull_weight, round(float(dv_sd) / CONTROL_EXTRA_STEP_MPS))
            g = self.grid
            S = speed_shift(g.speeds_mps.size, float(dv) / (g.speeds_mps[1] - g.speeds_mps[0])).astype(self.dtype)
            return mo._replace(T=S @ mo.T, M=S @ mo.M)
        return self._cached_motion(dt, pull_weight, None)

    def _cached_motion(self, dt: float, pull_weight: float, control: int | None) -> "_Motion":
        """``control``: None for the plain walk, else the control's extra sd in steps of
        :data:`CONTROL_EXTRA_STEP_MPS`."""
        w = round(float(pull_weight) * PULL_LEVELS) / PULL_LEVELS     # (predict checked [0, 1])
        key = (round(dt, 6), w, control)
        mo = self._motion_cache.get(key)
        if mo is not None:
            return mo
        g, cfg = self.grid, self.cfg
        # the speed step depends on dt alone: the weights' motion models of one dt share it
        T = self._speed_cache.get((key[0], control))
        if T is None:
            T = speed_step(g.speeds_mps, cfg, dt, control=control is not None,
                           extra_sd=0.0 if control is None else control * CONTROL_EXTRA_STEP_MPS)
            if len(self._speed_cache) < 64:
                self._speed_cache[(key[0], control)] = T
        shift = g.speeds_mps * dt / g.cell_m
        k0 = np.floor(shift).astype(np.int64)
        M, n, phi, free = T, None, None, None
        if self.profile_bins is not None and cfg.profile_rate_per_s > 0 and w > 0:
            gain = w * (1.0 - np.exp(-cfg.profile_rate_per_s * dt))
            M = T @ contraction(g.speeds_mps.size, 1.0 - gain)
            delta = gain * self.profile_bins
            nan = np.isnan(delta)
            delta = np.where(nan, 0.0, delta)
            n = np.floor(delta).astype(np.int64)
            phi = delta - n
            free = np.flatnonzero(nan) if nan.any() else None
        F = self.off_factor
        k0_off = np.floor(shift / F).astype(np.int64)
        frac = shift - k0
        dt_ = self.dtype            # the model in the beliefs' precision (the smoother's products too)
        cast = (lambda a: None if a is None else a.astype(dt_))
        W = None if phi is None else translation_stencil(n, phi, dt_)
        mo = _Motion(cast(T), cast(M), n, cast(phi), W, free, k0, cast(frac), k0_off, cast(shift / F - k0_off))
        if len(self._motion_cache) < 64:
            self._motion_cache[key] = mo
        return mo

    def predict(self, dt: float, pull_weight: float = 1.0, dv: float | None = None, dv_sd: float = 0.0) -> None:
        """Speed random walk (and the pull towards the route's speed profile, when the
        filter has one, its rate times ``pull_weight`` in [0, 1]: :func:`pull_weight`), then
        the banded forward shift of each speed bin's mass; the same for the off-route layer
        (without the pull), the switch between the layers, and last the relocation of the
        route's layer (module docstring).

        ``dv``: the dead reckoning's change of speed over the step, m/s, a control input:
        every speed bin moves by it before the walk, whose core is then
        ``cfg.control_sd_mps2`` widened by ``dv_sd`` (m/s: the part of the change that may be a
        correction of the dead reckoning rather than motion); None, or
        ``control_sd_mps2 = 0``: the plain walk."""
        if not np.isfinite(dt) or dt < 0:
            raise ValueError(f"the time step must be finite and >= 0 (got {dt!r})")
        if not (np.isfinite(pull_weight) and 0.0 <= pull_weight <= 1.0):
            raise ValueError(f"the profile's pull weight must be in [0, 1] (got {pull_weight!r})")
        if dv is not None and not np.isfinite(dv):
            raise ValueError(f"the change of speed must be finite (got {dv!r})")
        if not (np.isfinite(dv_sd) and dv_sd >= 0):
            raise ValueError(f"the change of speed's sd must be finite and >= 0 (got {dv_sd!r})")
        cfg = self.cfg
        mo = self._motion(dt, pull_weight, dv, dv_sd)
        # the speed step of every cell at once (a matrix product, on one BLAS thread; with
        # the profile's contraction in it), the translation towards the profile per cell,
        # then the shift, the switch and the relocation in one pass (joint_kernels)
        with _one_blas_thread(*self._b.shape[::-1]):
            np.matmul(mo.M.T, self._b, out=self._bt)
            if mo.free is not None:       # cells with no profile: the speed step alone
                self._bt[:, mo.free] = mo.T.T @ self._b[:, mo.free]
            if self._off is not None:
                np.matmul(mo.T.T, self._off, out=self._off_bt)
        n, phi, W = (_NO_CELLS_I, self._no_cells, self._no_W) if mo.n is None else (mo.n, mo.phi, mo.W)
        out = self._other(self._buf, self._b)
        r, q_l, q_j, F = cfg.relocate_prob, cfg.leave_prob, cfg.join_prob, self.off_factor
        sc = self._scale
        if self._off is not None:
            # the shadow moves without the route's speed profile, on its coarser cells; then
            # the switch (what leaves is summed into the coarse cell, what joins is spread
            # evenly over its fine cells)
            _gather_shift(self._off_bt, mo.k0_off, mo.frac_off, self._off_moved)
            new_off = self._other(self._off_buf, self._off)
            _shift_finish(self._bt, n, phi, W, mo.k0, mo.frac, self._off_moved, F, q_l, q_j, r, sc,
                          out, new_off, self._tmp, self._over)
            self._off = new_off
        else:
            _shift_finish(self._bt, n, phi, W, mo.k0, mo.frac, self._no_off, 1, 0.0, 0.0, r, sc,
                          out, self._no_off, self._tmp, self._over)
        self._b, self._scale, self._marg = out, 1.0, None
        self._motions.append(mo)

    def update(self, seg_likelihood, v_meas: float | None, v_sd: float | None, *, window: int | None = None,
               cell_likelihood=None) -> float:
        """Multiply in one window's evidence; returns the log of its normaliser.

        ``v_meas``, ``v_sd``: the dead-reckoned speed and its sd, m/s; ``v_meas`` None: none
        (the dead reckoning does not know the speed).

        ``cell_likelihood`` (shape (n_cells,), optional): evidence that varies within a
        segment, such as the road-profile match (:mod:`fusion.vibration_map`)."""
        g, cfg = self.grid, self.cfg
        where = f" at window {window}" if window is not None else ""
        lik = np.array(seg_likelihood, float)      # (a copy: scaled below)
        if lik.shape != (g.n_segments,):
            raise ValueError(f"the segment likelihood has shape {lik.shape}, expected ({g.n_segments},){where}")
        if not np.all(np.isfinite(lik)) or np.any(lik < 0):
            raise ValueError(f"the segment likelihood holds NaN, inf or negative values{where}")
        if v_meas is None:
            # no dead-reckoned speed: no word on the speed (a likelihood centred on a guess
            # with a wide sd is not neutral: it leans towards the guess window after window)
            lv = np.ones(g.speeds_mps.size)
        else:
            if not (np.isfinite(v_meas) and np.isfinite(v_sd)):
                raise ValueError(f"the dead-reckoned speed is not finite ({v_meas!r} m/s, sd {v_sd!r}){where}")
            # (with the bins' own rounding, step² / 12: a reading between two bins with a sub-bin
            # sd, as after a stop, would otherwise leave every bin below the outliers' floor)
            r2 = v_sd ** 2 + cfg.speed_sd_floor ** 2 + (g.speeds_mps[1] - g.speeds_mps[0]) ** 2 / 12.0 + 1e-6
            lv = np.exp(-0.5 * (v_meas - g.speeds_mps) ** 2 / r2) / np.sqrt(2 * np.pi * r2)
            lv = (1.0 - cfg.speed_outlier) * lv + cfg.speed_outlier / (g.speeds_mps[-1] + g.speeds_mps[1])
        # each likelihood over its largest value (its scale goes to the log evidence): what the
        # kernels multiply in then lies in [0, 1] whatever its units, which single precision
        # needs (a likelihood of 1e-300 is 0 in float32)
        log_scale = float(np.log(_to_unit_max(lik)) + np.log(_to_unit_max(lv)))
        # the slow bins hear the segmentor only in part: l^w m^(1 - w), per segment; then per
        # cell (with the cell likelihood), for the kernel's rows
        m = float(lik.mean())
        cell_off = 1.0
        low_seg = lik[None, :] ** self._w_low[:, None] * (m ** (1.0 - self._w_low))[:, None]
        # (per cell by take along the rows: the gather of the transpose took 0.33 ms on 10^4 cells)
        pos, pos_low = np.take(lik, g.segment), np.take(low_seg, g.segment, axis=1)
        dt = self.dtype
        if cell_likelihood is not None:
            cl = np.array(cell_likelihood, dtype=float)
            if cl.shape != (g.centres_m.size,) or not np.all(np.isfinite(cl)) or np.any(cl < 0):
                raise ValueError(f"the cell likelihood must be {g.centres_m.size} finite values >= 0{where}")
            # (off the route the cell ratio is 1: that scales too, and stays at most 1)
            top = _to_unit_max(cl, at_least=0.0 if self._off is None else 1.0)
            log_scale += float(np.log(top))
            cell_off = 1.0 / top
            pos = pos * cl
            pos_low *= cl[None, :]
        self._normalise()     # two updates with no prediction between: the first one's scale
        nv, nc = self._b.shape
        mc, mv = np.empty(nc, dt), np.zeros(nv, dt)
        post = self._other(self._buf, self._b)
        pos, pos_low, lv = pos.astype(dt, copy=False), pos_low.astype(dt, copy=False), lv.astype(dt, copy=False)
        z_on = _weigh_marginals(self._b, pos, pos_low, lv, post, mc, mv)
        z = z_on
        pos_off = 0.0
        if self._off is not None:
            # off the route: no position evidence (the segmentor's mean; a cell ratio of 1)
            pos_off = m * cell_off
            post_off = self._other(self._off_buf, self._off)
            z += _weigh_off(self._off, pos_off, lv, post_off, self.off_factor, mc, mv, self._off_tmp)
        if not np.isfinite(z) or z <= 0:
            # the belief before this window is kept (the weighed one went to the other array)
            raise ValueError(f"the evidence rules out every state{where} (normaliser {z!r})")
        self._b, self._scale = post, 1.0 / z
        if self._off is not None:
            self._off = post_off
        if not np.isfinite(self._scale) or (dt == np.float32 and z < SINGLE_NORMALISE_BELOW):
            # z below about 1e-308 (in single precision, whose range ends at 1e-38, below 1e-6): normalise now
            self._b /= z
            if self._off is not None:
                self._off /= z
            self._scale = 1.0
        self._marg = (mc / z, mv / z, z_on / z, (z - z_on) / z)     # (read out in float64)
        log_z = float(np.log(z)) + log_scale
        self.log_evidence += log_z
        if self.history is not None:
            self._normalise()
            self.history.append((self._b.astype(np.float32), tuple(self._motions), (pos, pos_low), lv,
                                 None if self._off is None else self._off.astype(np.float32), pos_off))
        self._motions = []
        return log_z

    # ------------------------------------------------------------------ smoothing
    def smoothed(self) -> list[JointEstimate]:
        """Forward-backward on the same model over every window so far (needs
        ``keep_history=True``): the posterior of each window given all the evidence."""
        if self.history is None:
            raise RuntimeError("smoothing needs JointFilter(..., keep_history=True)")
        with _one_blas_thread(*self._b.shape[::-1]):
            return [self._estimate_of(*b) for b in self.smoothed_beliefs(0)]

    def fixed_lag(self, lag: int) -> JointEstimate:
        """The posterior of the window ``lag`` windows back given the evidence up to now."""
        if self.history is None:
            raise RuntimeError("fixed-lag estimates need JointFilter(..., keep_history=True)")
        if not self.history:
            raise RuntimeError("no window has been filtered yet")
        n = len(self.history)
        first = max(0, n - 1 - int(lag))
        with _one_blas_thread(*self._b.shape[::-1]):
            return self._estimate_of(*self.smoothed_beliefs(first)[0])

    def smoothed_beliefs(self, first: int = 0) -> list[tuple]:
        """(on-route, off-route or None) smoothed beliefs of the windows ``first..`` kept so
        far, speed-major as the filter keeps them (:func:`fusion.estimators.joint_smoother.smoothed_beliefs`;
        needs ``keep_history=True``)."""
        if self.history is None:
            raise RuntimeError("smoothing needs JointFilter(..., keep_history=True)")
        return smoothed_beliefs(self, first)

    def _estimate_of(self, belief: np.ndarray, off: np.ndarray | None = None,
                     log_evidence: float = 0.0) -> JointEstimate:
        """What a speed-major belief (and off-route layer) reports."""
        m, v, a, b = _marginals(belief, _NO_OFF if off is None else off, self.off_factor)
        return estimate_from_marginals(m, v, a, b, self.grid, log_evidence)

    # ------------------------------------------------------------------ read-outs
    def position_marginal(self) -> np.ndarray:
        """The on-route belief over the cells (summed over speed)."""
        self._normalise()
        return self._b.sum(axis=0)

    @property
    def on_route_prob(self) -> float:
        if self._off is None:
            return 1.0
        a, b = float(self._b.sum()), float(self._off.sum())     # the pending scale cancels
        return a / (a + b)

    def estimate(self, log_evidence: float = 0.0) -> JointEstimate:
        if self._marg is not None:          # the marginals the last update took on its way
            return estimate_from_marginals(*self._marg, self.grid, log_evidence)
        self._normalise()
        return self._estimate_of(self._b, self._off, log_evidence)


class _Motion(NamedTuple):
    """One step's motion model (:meth:`JointFilter._motion`)."""

    T: np.ndarray               #: the speed step, (n_speeds, n_speeds), row-stochastic
    M: np.ndarray               #: the speed step and the profile's contraction: T @ contraction
    n: np.ndarray | None        #: per cell, the whole bins of the translation towards the profile
    phi: np.ndarray | None      #: and its fraction (None: no profile)
    W: np.ndarray | None        #: the translation's stencil over speed bins (joint_kernels.translation_stencil)
    free: np.ndarray | None     #: the cells with no profile (the speed step alone), or None
    k0: np.ndarray              #: per speed bin, the whole cells of the position shift
    frac: np.ndarray            #: and its fraction
    k0_off: np.ndarray          #: the same on the off-route layer's cells
    frac_off: np.ndarray


def _to_unit_max(x: np.ndarray, at_least: float = 0.0) -> float:
    """Divide ``x`` in place by its largest value (or ``at_least``, if that is more; by 1
    where both are 0); returns the divisor."""
    top = max(float(x.max()), at_least)
    if top <= 0:
        return 1.0
    x /= top
    return top


#: no off-route layer (:func:`_marginals`, :func:`_shift_finish`: speed-major, no cells)
_NO_OFF = np.zeros((1, 0))
#: no translation towards a speed profile (:func:`_shift_finish`)
_NO_CELLS, _NO_CELLS_I = np.zeros(0), np.zeros(0, np.int64)


