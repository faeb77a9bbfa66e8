"""The route's speed profile: how fast the training drives went at each point of the route.

Learned in :meth:`fusion.RoutePositioner.fit` from the training windows' labels (their
along-track distance and time, from GNSS or truth): the speed of a window is the central
difference of its neighbours' distances; per ``step_m`` of route, the trimmed mean over
every drive (the mean, not the median: where some drives stop at a light and others pass,
the typical speed lies between), and the share of windows standing there. Stretches no
drive covered take their neighbours' values.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.special import ndtr

from .estimators.joint import START_FLAT_M

__all__ = ["SpeedProfile", "learn_speed_profile"]


#: the start's speed prior (:meth:`SpeedProfile.start_speed_pmf`): up to this many times the
#: route's highest typical speed, plus a margin, m/s
START_CAP_FACTOR = 1.5
START_CAP_MARGIN_MPS = 2.0
#: and, of the moving share, all but ``START_TAIL`` about the training drives' typical speed at
#: the start (the profile's first bin), with an sd of ``START_SPEED_SD_MPS`` or half that speed,
#: whichever is more; the tail alike up to the cap
START_SPEED_SD_MPS = 3.0
START_TAIL = 0.2
#: the spread of a training drive's first label about where it began, m: a phone's GNSS fix is
#: off by about 4.9 m (95 %) in the open (SIMULATION_FACTS.md §5, quoting GPS.gov), more in a
#: street; the labels come from those fixes
START_SD_M = 5.0


class SpeedProfile(NamedTuple):
    step_m: float
    speed_mps: np.ndarray     #: shape (n_bins,), typical speed per bin, m/s
    stop_share: np.ndarray    #: shape (n_bins,), share of windows standing (< 0.5 m/s) there
    count: np.ndarray         #: shape (n_bins,), windows per bin
    mean_speed_mps: float     #: the training drives' mean speed along the route (stops included)
    start_m: np.ndarray | None = None   #: each training drive's first labelled window, m (None: not kept)

    def at(self, s_m) -> np.ndarray:
        """Typical speed at along-track distances ``s_m``, m/s."""
        centres = (np.arange(self.speed_mps.size) + 0.5) * self.step_m
        return np.interp(np.asarray(s_m, float), centres, self.speed_mps)

    def start_speed_pmf(self, speeds_mps) -> np.ndarray:
        """The speed at the route's start before any evidence, over the bins ``speeds_mps``
        (the first at 0): the share of the training windows standing in the route's first
        bin (:attr:`stop_share`, kept within 0.05-0.95: a share of time, so a drive that waits
        there long weighs more than one that sets off at once) at 0, and the rest about the
        training drives' typical speed in that bin (:data:`START_SPEED_SD_MPS`), with a
        :data:`START_TAIL` alike up to ``START_CAP_FACTOR`` times the route's highest typical
        speed plus ``START_CAP_MARGIN_MPS`` (within 5-30 m/s): a drive may begin moving, but
        not at speeds the route never sees. (All of the moving share alike up to the cap
        had given a one-drive model whose drive set off there at 4 m/s a start speed of 14
        m/s on average, and its test drives were placed 17 m ahead at their first window;
        ``python -m fusion.benchmark one-drive``: car-one 16.9 -> 16.7 m, car-quick the
        same.) Where the dead reckoning cannot tell the speed yet (a
        scooter whose stillness its rider's sway hides), a uniform 0-30 m/s ran the belief
        ahead of a standing vehicle by 30-40 m in its first windows (simulated scooter, test
        drive d029). On the validation drives of ``python -m fusion.pipeline`` with the
        models of commit 0ea1711, ours' mean error: scooter 17.21 -> 16.77 m, car 6.44 ->
        6.37 m (max the same)."""
        v = np.asarray(speeds_mps, float)
        if v.ndim != 1 or v.size < 2 or v[0] != 0.0 or np.any(np.diff(v) <= 0):
            raise ValueError("the speed bins must rise from 0")
        p0 = float(np.clip(self.stop_share[0], 0.05, 0.95))
        top = float(np.max(self.speed_mps))
        cap = float(np.clip(START_CAP_FACTOR * top + START_CAP_MARGIN_MPS, 5.0, 30.0))
        inside = (v <= cap + 1e-9).astype(float)
        # (the bin's typical speed counts its standing windows too: the moving ones' is that
        # over the moving share)
        v0 = min(float(self.speed_mps[0]) / max(1.0 - float(self.stop_share[0]), 0.1), cap)
        near = inside * np.exp(-0.5 * ((v - v0) / max(START_SPEED_SD_MPS, 0.5 * v0)) ** 2)
        pmf = (1.0 - p0) * ((1.0 - START_TAIL) * near / near.sum() + START_TAIL * inside / inside.sum())
        pmf[0] += p0
        return pmf

    def start_position_pmf(self, centres_m, cell_m: float) -> np.ndarray | None:
        """Where a drive begins before any evidence, over cells of ``cell_m`` centred at
        ``centres_m``: the training drives' first labelled windows (:attr:`start_m`), each
        spread by a Gaussian of sd ``START_SD_M`` (their labels' own error, GNSS at a
        standstill; its mass before the first cell is the first cell's, and past the last
        the last's), a mixture over the drives, with one more component, the route's first
        ``START_FLAT_M`` alike (:data:`fusion.estimators.joint.START_FLAT_M`), weighed as one
        more drive (what a model without starts assumes): a drive that began elsewhere (off
        the route, a late first fix) weighs its own share only, and a single training drive's
        start is not taken as certain. None
        where no start was kept (a model saved before: the route's first 20 m alike). The
        route built from the same drives' GNSS begins where they do, so the mixture sits near
        its start: simulated car and scooter drives, standing there at first, had been placed
        10-15 m ahead for their first 10-15 windows."""
        if self.start_m is None or self.start_m.size == 0:
            return None
        c = np.asarray(centres_m, float)
        h = START_SD_M
        # the mass of each cell under each drive's Gaussian (cells of cell_m around c); what
        # lies before the first cell is the first cell's and what lies past the last the
        # last's: a vehicle before the route's start is at its start along the route (as a
        # projection places it), not spread over the cells ahead (with the cell's sd, 8 m,
        # that had put standing simulated scooters 9 m ahead at their first window)
        lo, hi = (c - 0.5 * cell_m)[:, None], (c + 0.5 * cell_m)[:, None]
        lo[0], hi[-1] = -np.inf, np.inf
        m = self.start_m[None, :]
        each = ndtr((hi - m) / h) - ndtr((lo - m) / h)
        flat = (np.arange(c.size) < max(1, int(np.ceil(START_FLAT_M / cell_m)))).astype(float)
        pmf = each.sum(axis=1) + flat / flat.sum()
        return pmf / pmf.sum()

    def to_dict(self) -> dict:
        return {"step_m": self.step_m, "speed_mps": self.speed_mps.tolist(), "stop_share": self.stop_share.tolist(),
                "count": self.count.astype(int).tolist(), "mean_speed_mps": self.mean_speed_mps,
                **({} if self.start_m is None else {"start_m": self.start_m.tolist()})}

    @classmethod
    def from_dict(cls, d: dict, length_m: float, where) -> "SpeedProfile":
        """Checked: the sizes fit the route, the values are finite speeds and shares."""
        try:
            step = float(d["step_m"])
            sp, st, ct = (np.asarray(d[k], float) for k in ("speed_mps", "stop_share", "count"))
            mean = float(d["mean_speed_mps"])
            start = d.get("start_m")
            if start is not None:
                if not (isinstance(start, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                        for x in start)):
                    raise TypeError("start_m is not a list of numbers")
                start = np.asarray(start, float)
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"{where}: key 'speed_profile' is malformed ({exc})") from None
        n = int(np.ceil(length_m / step)) if step > 0 else -1
        if not (step > 0 and sp.shape == st.shape == ct.shape == (n,)):
            raise ValueError(f"{where}: key 'speed_profile' does not fit the {length_m:.0f} m route "
                             f"({sp.size} bins of {step} m)")
        if not (np.all(np.isfinite(sp)) and np.all((sp >= 0) & (sp < 100)) and np.all((st >= 0) & (st <= 1))
                and np.isfinite(mean) and 0 <= mean < 100):
            raise ValueError(f"{where}: key 'speed_profile' holds values that are not speeds (0-100 m/s) "
                             f"or shares (0-1)")
        if start is not None and not (start.ndim == 1 and np.all(np.isfinite(start))
                                      and np.all((start >= -1.0) & (start <= length_m + 1.0))):
            raise ValueError(f"{where}: key 'speed_profile' holds start positions that are not on the "
                             f"{length_m:.0f} m route")
        return cls(step, sp, st, ct, mean, start)


def learn_speed_profile(s_m, time_s, lengths, length_m: float, *, step_m: float = 10.0,
                        max_gap_s: float = 2.5) -> SpeedProfile:
    """The profile from labelled windows of several drives.

    Parameters
    ----------
    s_m, time_s : ndarray, shape (n_windows,)
        Along-track label and centre time of each window, drives one after the other.
    lengths : ndarray of int
        Windows per drive.
    """
    s_m, time_s = np.asarray(s_m, float), np.asarray(time_s, float)
    if np.any(np.asarray(lengths, int) < 0) or int(np.sum(lengths)) != s_m.size or time_s.size != s_m.size:
        raise ValueError(f"the drives' window counts ({int(np.sum(lengths))}) must be >= 0 and add up to the "
                         f"labels ({s_m.size}) and their times ({time_s.size})")
    n_bins = int(np.ceil(length_m / step_m))
    if time_s.size > 1:   # windows further apart than the default gap (long windows) still count
        max_gap_s = max(max_gap_s, 1.25 * float(np.median(np.abs(np.diff(time_s)))))
    speeds, where = [], []
    start = 0
    for n in np.asarray(lengths, int):
        s, t = s_m[start:start + n], time_s[start:start + n]
        start += n
        if n < 3:
            continue
        dt = t[2:] - t[:-2]
        ok = (dt > 0) & (dt <= 2 * max_gap_s)
        v = (s[2:] - s[:-2])[ok] / dt[ok]
        speeds.append(np.maximum(v, 0.0))
        where.append(s[1:-1][ok])
    if not speeds:
        raise ValueError("no drive has three consecutive labelled windows: no speed profile can be learned")
    v, s = np.concatenate(speeds), np.concatenate(where)
    b = np.clip((s / step_m).astype(int), 0, n_bins - 1)
    prof, stop, count = np.full(n_bins, np.nan), np.full(n_bins, np.nan), np.bincount(b, minlength=n_bins)
    for k in np.flatnonzero(count):
        vk = np.sort(v[b == k])
        cut = int(0.1 * vk.size)
        prof[k] = vk[cut:vk.size - cut].mean() if vk.size - 2 * cut > 0 else vk.mean()
        stop[k] = np.mean(vk < 0.5)
    known = np.flatnonzero(count)
    centres = np.arange(n_bins)
    prof = np.interp(centres, known, prof[known])
    stop = np.interp(centres, known, stop[known])
    # a light smoothing over +-2 bins (the labels' own error is a few metres)
    k = np.ones(5) / 5
    prof = np.convolve(np.pad(prof, 2, mode="edge"), k, mode="valid")
    n_of = np.asarray(lengths, int)
    first = np.cumsum(n_of) - n_of
    start = s_m[first[n_of > 0]]
    return SpeedProfile(float(step_m), prof, stop, count.astype(float), float(np.mean(v)),
                        np.clip(start, 0.0, float(length_m)))
