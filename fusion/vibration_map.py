"""Road-profile matching: position from the road's vibration signature in the distance domain.

The segmentor answers "which of N segments" from 2 s of data, a function of time. The road's
roughness is a function of position. Matching the measured vibration, laid out by the
dead-reckoned distance, to a map of the route learned from earlier drives places the vehicle
within metres where the road has a signature (terrain-aided navigation, as Dean, Martini and
Brennan, ACC 2008, did with a pitch sensor and a road-grade map).

The signal
    The vertical specific force of P's level frame (20 Hz, low-passed at 10 Hz, gravity
    removed), less each 2 s window's mean; its RMS over blocks of 0.25 s, in log:
    :func:`window_envelopes`. Every accepted rate passes P, so the band (about 0.5-10 Hz) is
    the same for every phone. Vibration grows with speed and with the car's and the holder's
    gain. The gain is removed by normalising: each training drive is standardised before it
    enters the map, and each query stretch before it is matched (a normalised correlation is
    blind to gain and offset). The speed is removed as a power law: ``fit`` learns the log
    envelope's slope in log speed (:func:`speed_exponent`, each training drive about its own
    means; 0.73 on the simulated ``car``), and every envelope, in the map and in the queries,
    loses ``k log(v)`` at its speed. A stretch driven through a slow-down would otherwise
    correlate best where the map's drives slowed down, whatever the road: on the simulated
    ``car`` one test drive's belief split 900 m along the route after a stop the map's drives
    did not make (session 23, on cached inputs: that drive's mean error 15.0 -> 6.7 m, the 20
    validation and test drives' 5.88 -> 5.43 m; one-drive models of ``car-quick`` 17.2 ->
    13.8 m and of ``car-one`` 13.4 -> 11.6 m; ``car-quick``'s own 6.25 -> 6.19 m).

The map (:class:`VibrationMap`, learned in :meth:`fusion.RoutePositioner.fit`)
    Cells of ``cell_m`` (2 m) along the route. Each training drive's envelope samples are
    placed by its labels (GNSS), interpolated onto the cells it covers while moving, and
    averaged over drives. The drives are then registered to each other: each one is shifted
    by the lag (within ``max_shift_m``) that best correlates it with the map of the others,
    and the map is rebuilt (GNSS is off by metres, slowly). Stored with the model.

The observation (:class:`ProfileMatcher`, one per drive, in :class:`fusion.fuser.Fuser`)
    The last ``stretch_m`` of moving envelope samples behind the window's centre (where the
    filter's state is), laid out by the dead-reckoned distance (divided by the learned speed
    scale) and interpolated onto the map's cells; for every end cell that the
    filter's predicted belief allows (never the whole route), the normalised correlation
    ``r`` of the stretch with the map ending there, maximised over a few distance scales
    (the dead reckoning's scale error).

    The likelihood is a ratio against "not here": if the vehicle is at cell ``c``, the
    correlation there is drawn from the on-place distribution ``p1`` and every other one
    from the null ``p0`` (a stretch against a place it was not driven); off the route, all
    of them are null. So the evidence for cell ``c`` against "off the route" is
    ``LR(r_c) = p1(r_c) / p0(r_c)``, and 1 is what "off the route" gets
    (:mod:`fusion.estimators.joint`). Both are Gaussians learned in :func:`learn_vibration_map`
    by leave-one-drive-out: each training drive's stretches against the map of the others,
    where they were driven (``p1``) and elsewhere on the route (``p0``), maximised over
    the same scales. ``log LR`` is made non-decreasing in ``r`` (an anti-correlation is
    not evidence of being here) and capped at ``mu1 + 2 sd1``. A map of one drive has no
    other drive to be matched where it was driven: ``p1`` is then a default, and ``p0`` the
    drive's own stretches against its own map far from where they were taken.

    A window's cell likelihood is ``LR(r)^(gain * dd / stretch_m)``, with ``dd`` the
    distance driven in this window: the stretches of successive windows overlap, and this
    way a stretch's worth of driving counts once, not once per window. ``gain``
    (``JointFilterConfig.vibration_gain``) is chosen by :meth:`fusion.RoutePositioner.tune`
    on held-out drives; 0 turns it off. It sharpens the shape along the route only: the
    cells are then scaled so that their mean under the predicted belief is that of
    ``LR(r)^(dd / stretch_m)``, and the evidence for being on the route at all stays as
    learned (a gain tuned for position would otherwise make the on-route chance swing).
    Outside the band that is matched, and where the map does not cover a stretch (no
    training drive passed it moving), there is no evidence either way: a log ratio of 0.
    Where the map is flat (a smooth new road), ``r`` is null-like everywhere: no cell gains
    against another, the filter rests on the segmentor and the dead reckoning, and its sd
    shows it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

__all__ = ["BLOCK_S", "window_envelopes", "VibrationMap", "learn_vibration_map", "speed_exponent", "ProfileMatcher"]

#: envelope block length, s (5 samples of P's 20 Hz)
BLOCK_S = 0.25
#: below this speed the envelope is idle vibration, not road, m/s
MIN_SPEED_MPS = 2.0
#: the largest speed exponent believed (:func:`speed_exponent`): road vibration's RMS grows
#: about as speed to a power of 1 or less over the band that P keeps
SPEED_EXPONENT_MAX = 3.0
#: the largest hole in a stretch that is bridged (a slow stretch, a dropout), m
MAX_GAP_M = 20.0
#: the stretch of route matched beyond the predicted belief on either side, m
BAND_MARGIN_M = 300.0
#: the dead reckoning's distance scales a query is tried at (a drive's scale error reaches
#: 20-30 % where the learned scale does not fit it; the road-profile issue's own measurement
#: on two real passes searched 0.80-1.25)
QUERY_SCALES = (0.85, 0.92, 1.0, 1.08, 1.17)


def window_envelopes(windows, rate_hz: float = 20.0) -> np.ndarray:
    """Log RMS of each window's vertical specific force (channel 2 of P's level frame, less
    the window's mean) over blocks of :data:`BLOCK_S`, shape (n_windows, blocks)."""
    w = np.asarray(windows, float)
    if w.ndim != 3 or w.shape[2] < 3:
        raise ValueError(f"windows must have shape (n, samples, 6) (got {w.shape})")
    z = w[:, :, 2] - w[:, :, 2].mean(axis=1, keepdims=True)
    per = max(1, int(round(BLOCK_S * rate_hz)))
    nb = z.shape[1] // per
    if nb < 1:
        raise ValueError(f"windows of {z.shape[1]} samples are shorter than one {BLOCK_S} s block")
    blocks = z[:, :nb * per].reshape(z.shape[0], nb, per)
    return np.log(np.sqrt(np.mean(blocks ** 2, axis=2)) + 1e-3)


def block_times(t_start_s, n_blocks: int, rate_hz: float = 20.0) -> np.ndarray:
    """Centre time of each envelope block, shape (n_windows, n_blocks)."""
    per = max(1, int(round(BLOCK_S * rate_hz)))
    return np.asarray(t_start_s, float)[:, None] + (np.arange(n_blocks) + 0.5) * per / rate_hz


def _standardise(x, finite: bool = False):
    """``x`` less its mean, over its sd (NaN ignored; ``finite``: the caller knows there is
    none, and the plain reductions give the same numbers faster)."""
    x = np.asarray(x, float)
    sd = x.std() if finite else np.nanstd(x)
    return (x - (x.mean() if finite else np.nanmean(x))) / (sd if sd > 0 else 1.0)


#: the correlation distributions (mean, sd) on the place and off it, when a map has too few
#: drives or stretches to learn them: leave-one-out on the simulated ``car`` gave about the
#: first. The null is learned even from one drive (:func:`_calibrate`); where the stretches are
#: too few even for that, this is the null of maps of one drive: leave-one-out on two
#: ``car-one`` drives gave (0.148, 0.162) and (0.147, 0.156) (the 0.1 +- 0.12 used before, a
#: narrower null, made a one-drive model take chance peaks for strong evidence)
DEFAULT_R_ON = (0.55, 0.2)
DEFAULT_R_OFF = (0.15, 0.16)


@dataclass
class VibrationMap:
    """The route's vibration signature: standardised log envelope per cell."""

    cell_m: float
    values: np.ndarray    #: shape (n_cells,), NaN where no training drive passed moving
    n_drives: np.ndarray  #: shape (n_cells,), drives that cover each cell
    shifts_m: list        #: the registration shift applied to each training drive, m
    r_on: tuple = DEFAULT_R_ON    #: (mean, sd) of a stretch's correlation where it was driven
    r_off: tuple = DEFAULT_R_OFF  #: and elsewhere (the null)
    n_calibration: int = 0        #: stretches behind ``r_on`` (0: its default; a map of one drive learns ``r_off`` alone)
    speed_exponent: float = 0.0   #: the log envelope's slope in log speed, removed from map and queries (0: none)

    def log_ratio(self, r) -> np.ndarray:
        """``log p1(r) / p0(r)`` of the module docstring, non-decreasing, capped; 0 (no
        evidence) when the map's correlations on the place are no higher than off it."""
        (m1, s1), (m0, s0) = self.r_on, self.r_off
        if not m1 > m0:
            return np.zeros(np.shape(r))
        r = np.minimum(np.maximum(np.asarray(r, float), m0), m1 + 2.0 * s1)

        def lr(x):
            return (-0.5 * ((x - m1) / s1) ** 2 + 0.5 * ((x - m0) / s0) ** 2 + np.log(s0 / s1))
        # between m0 and the cap the quadratic may dip (s0 > s1): its running maximum
        if s0 > s1:
            grid = np.linspace(m0, m1 + 2.0 * s1, 257)
            return np.interp(r, grid, np.maximum.accumulate(lr(grid)))
        return lr(r)

    @property
    def n_cells(self) -> int:
        return int(self.values.size)

    def to_dict(self) -> dict:
        return {"cell_m": float(self.cell_m), "values": [None if not np.isfinite(v) else float(v)
                                                        for v in self.values],
                "n_drives": [int(n) for n in self.n_drives], "shifts_m": [float(s) for s in self.shifts_m],
                "n_cells": self.n_cells, "r_on": [float(x) for x in self.r_on],
                "r_off": [float(x) for x in self.r_off], "n_calibration": int(self.n_calibration),
                "speed_exponent": float(self.speed_exponent)}

    @classmethod
    def from_dict(cls, d: dict, length_m: float, where="") -> "VibrationMap":
        try:
            cell = float(d["cell_m"])
            vals = np.array([np.nan if v is None else float(v) for v in d["values"]])
            cnt = np.array([int(n) for n in d["n_drives"]])
            shifts = [float(s) for s in d.get("shifts_m", [])]
            r_on = tuple(float(x) for x in d.get("r_on", DEFAULT_R_ON))
            r_off = tuple(float(x) for x in d.get("r_off", DEFAULT_R_OFF))
            n_cal = int(d.get("n_calibration", 0))
            k_v = float(d.get("speed_exponent", 0.0))
            if not (np.isfinite(k_v) and 0.0 <= k_v <= SPEED_EXPONENT_MAX):
                raise ValueError(f"speed_exponent {k_v} must be in [0, {SPEED_EXPONENT_MAX}]")
            if len(r_on) != 2 or len(r_off) != 2 or not all(np.isfinite(r_on + r_off)) \
                    or min(r_on[1], r_off[1]) <= 0 or not all(abs(x) <= 1.0 for x in r_on + r_off):
                raise ValueError(f"r_on {r_on} and r_off {r_off} must be (mean, sd > 0) of a correlation")
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{where}: vibration_map is damaged ({type(exc).__name__}: {exc})") from None
        expect = int(d.get("n_cells", np.ceil(length_m / cell) if cell > 0 else -1))
        if cell > 0 and abs(expect * cell - length_m) > cell + 1e-6:
            expect = -1
        if not (0.1 <= cell <= 50) or vals.size != expect or cnt.size != vals.size \
                or np.any(np.abs(vals[np.isfinite(vals)]) > 1e3) or np.any(cnt < 0):
            raise ValueError(f"{where}: vibration_map does not fit the {length_m:.0f} m route "
                             f"({vals.size} cells of {cell} m)")
        return cls(cell, vals, cnt, shifts, r_on, r_off, n_cal, k_v)


def _drive_profile(env, s_blocks, v_blocks, cell_m, n_cells):
    """One drive's standardised envelope interpolated onto the cells it covered moving
    (NaN elsewhere)."""
    mv = v_blocks >= MIN_SPEED_MPS
    out = np.full(n_cells, np.nan)
    if mv.sum() < 10:
        return out
    e, s = _standardise(env[mv]), s_blocks[mv]
    order = np.argsort(s, kind="stable")
    e, s = e[order], s[order]
    centres = (np.arange(n_cells) + 0.5) * cell_m
    inside = (centres >= s[0]) & (centres <= s[-1])
    out[inside] = np.interp(centres[inside], s, e)
    # no interpolation across gaps longer than 20 m (a stop, a dropout)
    gap = np.diff(s) > 20.0
    if gap.any():
        k = np.searchsorted(s, centres[inside]) - 1
        bad = gap[np.clip(k, 0, gap.size - 1)]
        idx = np.flatnonzero(inside)[bad]
        out[idx] = np.nan
    return out


def _nan_corr(a, b):
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 20:
        return np.nan
    x, y = a[ok] - a[ok].mean(), b[ok] - b[ok].mean()
    d = np.sqrt((x * x).sum() * (y * y).sum())
    return float((x * y).sum() / d) if d > 0 else np.nan


def _shift(p, k):
    out = np.full_like(p, np.nan)
    if k > 0:
        out[k:] = p[:-k]
    elif k < 0:
        out[:k] = p[-k:]
    else:
        out[:] = p
    return out


def learn_vibration_map(env, t_blocks, s_windows, t_windows, lengths, length_m: float, *,
                        cell_m: float = 2.0, max_shift_m: float = 20.0,
                        stretch_m: float = 200.0) -> VibrationMap | None:
    """The map from training drives.

    ``env`` and ``t_blocks`` (n_windows, blocks): envelopes and their times; ``s_windows``,
    ``t_windows``: each window's label (distance along the route, m) and centre time, drive
    after drive (``lengths`` windows each). None when no drive moved along enough of the route.
    """
    n_cells = int(np.ceil(length_m / cell_m))
    drives = []
    i = 0
    for n in lengths:
        s_w, t_w = s_windows[i:i + n], t_windows[i:i + n]
        e_w, tb = env[i:i + n].ravel(), t_blocks[i:i + n].ravel()
        i += n
        if n < 3:
            continue
        s_b = np.interp(tb, t_w, s_w)
        v_w = np.gradient(s_w, t_w) if np.all(np.diff(t_w) > 0) else np.zeros_like(s_w)
        v_b = np.interp(tb, t_w, v_w)
        drives.append((e_w, s_b, v_b))
    if not drives:
        return None
    k_v = speed_exponent(drives)
    profiles = [_drive_profile(e - k_v * np.log(np.maximum(v, MIN_SPEED_MPS)), s_b, v, cell_m, n_cells)
                for e, s_b, v in drives]
    P = np.array(profiles)
    shifts = np.zeros(len(profiles), int)
    kmax = int(round(max_shift_m / cell_m))
    if len(profiles) >= 2:
        for k in range(len(profiles)):
            others = np.delete(P, k, axis=0)
            n_o = np.isfinite(others).sum(axis=0)
            if not n_o.any():
                continue
            ref = np.where(n_o > 0, np.nansum(others, axis=0) / np.maximum(n_o, 1), np.nan)
            best, best_r = 0, -np.inf
            for sh in range(-kmax, kmax + 1):
                r = _nan_corr(_shift(P[k], sh), ref)
                if np.isfinite(r) and r > best_r:
                    best, best_r = sh, r
            shifts[k] = best
        # the map stays where GNSS put it on average
        shifts -= int(round(np.median(shifts)))
        P = np.array([_shift(p, sh) for p, sh in zip(P, shifts)])
    cnt = np.isfinite(P).sum(axis=0)
    with np.errstate(invalid="ignore"):
        vals = np.where(cnt > 0, np.nansum(P, axis=0) / np.maximum(cnt, 1), np.nan)
    if np.isfinite(vals).sum() < 50:
        return None
    vals = _standardise(vals)
    r_on, r_off, n_cal = _calibrate(P, cell_m, stretch_m)
    return VibrationMap(float(cell_m), vals, cnt, [float(s * cell_m) for s in shifts], r_on, r_off, n_cal, k_v)


def speed_exponent(drives) -> float:
    """How the log envelope grows with log speed: the slope of a least-squares line through
    every moving block of the training drives, each drive about its own means (its phone's
    and holder's gain and its mean speed out), within [0, :data:`SPEED_EXPONENT_MAX`]; 0
    with too few blocks. ``drives``: (envelopes, distances, speeds) per drive."""
    num = den = 0.0
    n = 0
    for e, _, v in drives:
        mv = (v >= MIN_SPEED_MPS) & np.isfinite(e)
        if mv.sum() < 10:
            continue
        x = np.log(v[mv])
        x, y = x - x.mean(), e[mv] - e[mv].mean()
        num += float(x @ y)
        den += float(x @ x)
        n += int(mv.sum())
    if n < 100 or not den > 0:
        return 0.0
    return float(np.clip(num / den, 0.0, SPEED_EXPONENT_MAX))


#: the share of a stretch the map must cover for a correlation to be taken
MIN_COVER = 0.9


def _map_windows(values, valid, n: int):
    """The map's stretches of ``n`` cells, newest first (row j ends at cell j + n - 1 of
    ``values``, NaN-free, with ``valid`` marking the cells the map has): (windows, covered
    enough, mean, sd) per row."""
    W = sliding_window_view(values, n)[:, ::-1]
    V = sliding_window_view(np.asarray(valid, float), n)
    # per row, in blocks of rows: a reduction over the whole view at once would build
    # temporaries of rows x n (a 100 km map of 2 m cells with a 5 km stretch: about 1 GB)
    rows = W.shape[0]
    cover, mu, sd = np.empty(rows, bool), np.empty(rows), np.empty(rows)
    step = max(1, 2_000_000 // max(n, 1))
    for r0 in range(0, rows, step):
        blk = slice(r0, min(rows, r0 + step))
        cover[blk] = V[blk].mean(axis=1) >= MIN_COVER
        mu[blk], sd[blk] = W[blk].mean(axis=1), W[blk].std(axis=1)
    return W, cover, mu, sd


def _best_corr(qs, W, mu, sd, cover):
    """The best normalised correlation, over the standardised queries ``qs`` (one per
    scale, newest first), of each row of the map's stretches ``W`` (from
    :func:`_map_windows`); NaN where ``cover`` is False, None without a query. Every query
    in one matrix product (not one vector product per scale)."""
    if not qs:
        return None
    q = np.column_stack(qs)
    r = (W @ q / q.shape[0] - mu[:, None] * q.mean(axis=0)) / np.maximum(sd, 1e-6)[:, None]
    return np.where(cover, r.max(axis=1), np.nan)


def _gaussian_of(x) -> tuple:
    """(mean, sd) of correlation samples, the sd at least 0.03."""
    x = np.asarray(x, float)
    return float(x.mean()), float(max(x.std(), 0.03))


def _calibrate(P, cell_m: float, stretch_m: float):
    """(r_on, r_off, n): the correlation of a drive's stretches with the map of the other
    drives, where they were driven and elsewhere (module docstring); each the best over
    :data:`QUERY_SCALES`, as the matcher does. The defaults with fewer than 20 stretches.

    With one drive there is no other to be matched where it was driven: ``r_on`` is the
    default, but the null is still the road's own, the drive's stretches against its own map
    far from where they were taken (a smooth road, whose envelope changes slowly, has a wider
    null than a rough one; the defaults' narrower null made chance peaks strong evidence)."""
    n_q = max(10, int(round(stretch_m / cell_m)))
    if len(P) < 1:
        return DEFAULT_R_ON, DEFAULT_R_OFF, 0
    on, off = [], []
    n_off = 0                         # stretches behind ``off`` (each gives up to ~25 samples)
    nc = P.shape[1]
    step = max(1, n_q // 4)
    for k in range(len(P)):
        others = np.delete(P, k, axis=0) if len(P) > 1 else P
        n_o = np.isfinite(others).sum(axis=0)
        with np.errstate(invalid="ignore"):
            ref = np.where(n_o > 0, np.nansum(others, axis=0) / np.maximum(n_o, 1), np.nan)
        ok = np.isfinite(ref)
        m = np.where(ok, ref, 0.0)
        W, cover, mu, sd = _map_windows(m, ok, n_q)
        p = P[k]
        fin = np.isfinite(p)
        idx = np.arange(nc, dtype=float)
        for end in range(n_q - 1 + 2 * n_q, nc, step):
            j = end - n_q + 1
            if not cover[j]:
                continue
            qs = []
            for sc in QUERY_SCALES:
                back = np.arange(n_q) * sc              # cells behind the end, at this scale
                pos = end - back
                if pos[-1] < 0 or not fin[int(np.floor(pos[-1])):end + 1].mean() >= MIN_COVER:
                    continue
                good = fin[int(np.floor(pos[-1])):end + 1]
                qs.append(_standardise(np.interp(pos, idx[int(np.floor(pos[-1])):end + 1][good],
                                                 p[int(np.floor(pos[-1])):end + 1][good])))
            best = _best_corr(qs, W, mu, sd, cover)
            if best is None or not np.isfinite(best[j]):
                continue
            # on the place: within the registration's slack of a cell or two
            if len(P) > 1:
                near = best[max(0, j - 2):j + 3]
                on.append(float(np.nanmax(near)))
            far = np.r_[best[:max(0, j - 2 * n_q)], best[j + 2 * n_q:]]
            far = far[np.isfinite(far)]
            if far.size:
                off.extend(far[:: max(1, far.size // 25)].tolist())
                n_off += 1
    # (20 stretches, not 20 samples: a short route's few stretches give a null of chance)
    if len(P) == 1 and n_off >= 20:
        return DEFAULT_R_ON, _gaussian_of(off), 0
    if len(on) < 20 or len(off) < 20:
        return DEFAULT_R_ON, DEFAULT_R_OFF, 0
    return _gaussian_of(on), _gaussian_of(off), len(on)


class ProfileMatcher:
    """The vibration observation of one drive, window by window (see the module docstring)."""

    def __init__(self, vmap: VibrationMap, stretch_m: float = 200.0):
        self.map = vmap
        self.stretch_m = float(stretch_m)
        self.n_q = max(10, int(round(self.stretch_m / vmap.cell_m)))
        m = np.where(np.isfinite(vmap.values), vmap.values, 0.0)
        self._m = m
        self._valid = np.isfinite(vmap.values).astype(float)
        # every stretch of the map, once (row r: the cells ending at r + n_q - 1, newest first)
        self._windows = _map_windows(m, self._valid, self.n_q) if m.size >= self.n_q else None
        self.d_m = 0.0                 # dead-reckoned distance so far, m
        self._d = []                   # distances of the kept envelope samples
        self._e = []                   # and their values

    def push(self, env_blocks, speed_mps: float, dt: float) -> float:
        """Add a window's envelope blocks, the window's centre having moved on by
        ``speed_mps * dt`` since the last one; returns that distance.

        ``d_m`` is the distance at the window's centre, where the filter's state is; each
        block is placed at ``d_m + speed * (its time - the centre's)``, so windows that
        overlap (a stride shorter than the window) or a gap between windows place every
        block where it was driven. Blocks while slower than :data:`MIN_SPEED_MPS` are idle
        vibration and are left out."""
        v = max(float(speed_mps), 0.0)
        dd = v * max(float(dt), 0.0)
        self.d_m += dd
        e = np.asarray(env_blocks, float).ravel()
        if self.map.speed_exponent > 0 and v >= MIN_SPEED_MPS:
            e = e - self.map.speed_exponent * np.log(v)     # as the map was learned
        if v >= MIN_SPEED_MPS and e.size and np.all(np.isfinite(e)):
            offsets = (np.arange(e.size) + 0.5) * BLOCK_S - 0.5 * e.size * BLOCK_S
            self._d.extend((self.d_m + v * offsets).tolist())
            self._e.extend(e.tolist())
        # keep a stretch at the largest scale, and some
        keep = self.d_m - 1.3 * self.stretch_m
        while self._d and self._d[0] < keep:
            self._d.pop(0)
            self._e.pop(0)
        return dd

    def _stretch(self):
        """The envelope behind the window's centre: (distances back, unique and sorted; the
        mean envelope at each; the blocks at each), or None without any."""
        if not self._d:
            return None
        back = self.d_m - np.asarray(self._d)
        e = np.asarray(self._e)
        ok = back >= 0.0
        ub, inv = np.unique(back[ok], return_inverse=True)
        cnt = np.bincount(inv)
        return ub, np.bincount(inv, weights=e[ok]) / cnt, cnt

    def _query(self, stretch, scale: float):
        """The stretch (:meth:`_stretch`) on the map's cells at ``scale``, newest first; None
        while it does not reach ``stretch_m`` or has a hole of more than :data:`MAX_GAP_M`
        (interpolated by distance, so any speed fills it)."""
        if stretch is None:
            return None
        ub0, eu0, cnt0 = stretch
        n_ok = int(np.searchsorted(ub0 * scale, self.stretch_m + MAX_GAP_M, side="right"))
        if cnt0[:n_ok].sum() < 10:
            return None
        ub, eu = ub0[:n_ok] * scale, eu0[:n_ok]
        gaps = np.diff(np.concatenate([[0.0], ub]))
        if ub[-1] < self.stretch_m or gaps.max() > MAX_GAP_M:
            return None
        x = (np.arange(self.n_q) + 0.5) * self.map.cell_m
        return _standardise(np.interp(x, ub, eu), finite=True)     # (the envelopes pushed are finite)

    def correlation(self, lo: int, hi: int) -> np.ndarray | None:
        """Normalised correlation of the stretch with the map ending at each map cell
        ``lo..hi`` (inclusive), the best over :data:`QUERY_SCALES`; NaN where the map covers
        less than :data:`MIN_COVER` of the stretch ending there (no training drive passed it moving: no
        evidence either way); None without a stretch."""
        n = self.n_q
        lo = max(lo, n - 1)
        if hi < lo or not self._d:
            return None
        # row j: the map cells ending at lo + j, newest first
        rows = slice(lo - n + 1, hi - n + 2)
        W, cover, mu, sd = (x[rows] for x in self._windows)
        stretch = self._stretch()
        qs = [q for q in (self._query(stretch, sc) for sc in QUERY_SCALES) if q is not None]
        return _best_corr(qs, W, mu, sd, cover)

    def likelihood(self, cell_edges_m, prior_mass, gain: float, dd: float) -> np.ndarray | None:
        """Likelihood ratio against off the route over the filter's cells (edges
        ``cell_edges_m``, shape (n + 1,)) where ``prior_mass`` (shape (n,)) allows (1
        elsewhere); None when there is nothing to match yet."""
        if gain <= 0 or dd <= 0:
            return None
        pm = np.asarray(prior_mass, float)
        # the band: cells with mass within 1e-5 of the peak's (a relocation's uniform floor,
        # ~1e-8 of the peak, does not open the whole route)
        live = np.flatnonzero(pm > 1e-5 * pm.max())
        if live.size == 0:
            return None
        cm = self.map.cell_m
        # and BAND_MARGIN_M on either side: a belief that overshot (after a detour, which
        # is longer than the stretch it bypasses) can be pulled back by a match there
        lo = int(np.floor((cell_edges_m[live[0]] - BAND_MARGIN_M) / cm))
        hi = min(int(np.ceil((cell_edges_m[live[-1] + 1] + BAND_MARGIN_M) / cm)) - 1, self.map.n_cells - 1)
        lo_eff = max(lo, self.n_q - 1)
        r = self.correlation(lo_eff, hi)
        if r is None:
            return None
        w1 = dd / self.stretch_m
        # log ratio per map cell: 0 (a ratio of 1, no evidence) outside the band and where
        # the map does not cover the stretch
        llr = np.zeros(self.map.n_cells)
        llr[lo_eff:lo_eff + r.size] = np.where(np.isfinite(r), self.map.log_ratio(np.nan_to_num(r)), 0.0)
        a = np.clip(np.floor(np.asarray(cell_edges_m[:-1]) / cm).astype(int), 0, self.map.n_cells - 1)
        b = np.clip(np.ceil(np.asarray(cell_edges_m[1:]) / cm).astype(int), a + 1, self.map.n_cells)

        def per_cell(power):
            # the ratio's mean over the map cells of each filter cell, relative to exp(top)
            # (sums by reduceat, not differences of a cumulative sum: the ratios span many
            # orders of magnitude)
            x = power * w1 * llr
            top = max(float(x.max()), 0.0)
            lm = np.exp(x - top)
            return np.add.reduceat(np.append(lm, 0.0), np.column_stack([a, b]).ravel())[::2] / (b - a), top

        # the shape along the route is the ratio at ``gain``; its total against "off the
        # route" (the mean under the predicted belief) is the ratio as learned, power 1:
        # ``gain`` sharpens where on the route, not how sure the filter is of being on it
        shape, _ = per_cell(gain)
        total, top1 = per_cell(1.0)
        den = float(pm @ shape)
        if not den > 0:
            return None
        return shape * (float(pm @ total) / den * np.exp(top1))
