"""Routes and training labels from GNSS, against the simulator's truth.

What a user gets when the route and the labels come from the drives' own GNSS, as the
README's API and the CLI make them:

- the route's length from the first drive alone and from several, against the true route;
- the along-track label of every training drive (:meth:`fusion.Route.distance_along` on
  the route from GNSS) against the truth projected on that same route, at one-second steps,
  counting only the times that training labels (within 5 s of a fix; the positioner drops
  the others);
- the time structure of the GNSS error: the median second difference of 1 Hz positions,
  simulated beside the real phyphox exports (:func:`gnss_second_difference`);
- how hard the drives change speed: the steps of the GNSS speed over 2 s while moving
  (:func:`speed_steps`), simulated beside real, the figure the joint filter's speed walk is
  set from (``JointFilterConfig.accel_*``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pymap3d

from ..route import Route

__all__ = ["gnss_second_difference", "speed_steps", "run", "format_table"]


def gnss_second_difference(track) -> float:
    """Median |p[k+1] - 2 p[k] + p[k-1]| / dt² of a track's horizontal positions, m/s², over
    consecutive fixes 1 s apart (within 0.1 s); NaN with fewer than three such fixes."""
    ok = track.valid()
    t, la, lo = track.time_s[ok], track.lat_deg[ok], track.lon_deg[ok]
    if t.size < 3:
        return float("nan")
    e, n, _ = pymap3d.geodetic2enu(la, lo, 0.0, la[0], lo[0], 0.0)
    dt = np.diff(t)
    good = (np.abs(dt[:-1] - 1.0) < 0.1) & (np.abs(dt[1:] - 1.0) < 0.1)
    if not good.any():
        return float("nan")
    return float(np.median(np.hypot(np.diff(e, 2), np.diff(n, 2))[good]))


def speed_steps(track, *, step_s: float = 2.0, moving_mps: float = 1.0) -> np.ndarray:
    """The GNSS speed's change over ``step_s`` while moving (either end above ``moving_mps``),
    over ``step_s``, m/s², on a uniform clock (the speed interpolated linearly between fixes;
    none across a gap of more than 3 s). Empty without two usable fixes."""
    ok = track.valid() & np.isfinite(track.speed_mps)
    t, v = track.time_s[ok], track.speed_mps[ok]
    if t.size < 2:
        return np.zeros(0)
    tt = np.arange(t[0], t[-1], step_s)
    vv = np.interp(tt, t, v)
    j = np.clip(np.searchsorted(t, tt), 1, t.size - 1)
    near = (t[j] - t[j - 1]) <= 3.0
    a = np.diff(vv) / step_s
    keep = ((vv[1:] > moving_mps) | (vv[:-1] > moving_mps)) & near[1:] & near[:-1]
    return a[keep]


#: a speed step beyond this counts as hard (m/s² over the step)
HARD_STEP_MPS2 = 1.5


def _step_summary(steps) -> dict:
    a = np.concatenate(steps) if steps else np.zeros(0)
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "rms_mps2": float(np.sqrt(np.mean(a ** 2))),
            "p99_mps2": float(np.percentile(np.abs(a), 99)), "hard_share": float(np.mean(np.abs(a) > HARD_STEP_MPS2))}


def label_errors(route: Route, recording, truth, *, step_s: float = 1.0, near_fix_s: float = 5.0) -> np.ndarray:
    """|label - truth| along ``route`` at ``step_s`` steps where a fix lies within ``near_fix_s``, m."""
    t = np.arange(truth.time_s[0], truth.time_s[-1], step_s)
    tf = recording.gnss.time_s[recording.gnss.valid()]
    j = np.clip(np.searchsorted(tf, t), 1, tf.size - 1)
    near = np.minimum(np.abs(t - tf[j]), np.abs(t - tf[j - 1])) <= near_fix_s
    t = t[near]
    lab = route.distance_along(recording, t)
    lat, lon = np.interp(t, truth.time_s, truth.lat_deg), np.interp(t, truth.time_s, truth.lon_deg)
    ref = route.project(lat, lon, continuous=True).s_m
    return np.abs(lab - ref)


def run(campaign, *, n_refs=(1, 5, 29), real_dir: Path | None = None) -> dict:
    """Route length and label errors on a campaign's training drives; GNSS second differences."""
    from ..io.phyphox import read_phyphox

    train = campaign.split("train")
    recs = [campaign.recording(d) for d in train]
    truths = [campaign.truth(d) for d in train]
    true_len = campaign.route.length_m
    res = {"true_length_m": true_len, "n_train": len(train), "routes": {}}
    for k in n_refs:
        k = min(k, len(recs))
        route = Route.from_gnss(recs[:k], name=f"from {k} drives")
        errs = np.concatenate([label_errors(route, r, tr) for r, tr in zip(recs, truths)])
        res["routes"][str(k)] = {
            "length_m": route.length_m, "length_error_pct": 100.0 * (route.length_m / true_len - 1.0),
            "label_error_median_m": float(np.median(errs)), "label_error_p95_m": float(np.percentile(errs, 95)),
            "n_labels": int(errs.size)}
    sim_d2 = [gnss_second_difference(r.gnss) for r in recs]
    res["sim_second_difference_mps2"] = float(np.median(sim_d2))
    res["sim_speed_steps"] = _step_summary([speed_steps(r.gnss) for r in recs])
    if real_dir is not None and Path(real_dir).is_dir():
        tracks = {p.name: read_phyphox(p).gnss for p in sorted(Path(real_dir).iterdir()) if p.is_dir()}
        real = {k: gnss_second_difference(g) for k, g in tracks.items()}
        res["real_second_difference_mps2"] = real
        res["real_second_difference_median_mps2"] = float(np.median(list(real.values())))
        res["real_speed_steps"] = _step_summary([speed_steps(g) for g in tracks.values()])
        res["real_speed_steps_each"] = {k: _step_summary([speed_steps(g)]) for k, g in tracks.items()}
    return res


def speed_steps_line(res: dict) -> str | None:
    """One line: the 2 s speed steps while moving, simulated and real (None before they were kept)."""
    sim, real = res.get("sim_speed_steps"), res.get("real_speed_steps")
    if not sim or not sim.get("n"):
        return None

    def one(r):
        return (f"RMS {r['rms_mps2']:.2f} m/s², 99th percentile {r['p99_mps2']:.2f} m/s², "
                f"{100 * r['hard_share']:.1f} % beyond {HARD_STEP_MPS2:g} m/s² ({r['n']} steps)")
    line = f"GNSS speed steps over 2 s while moving: simulated {one(sim)}"
    if real and real.get("n"):
        line += f"; real {one(real)}"
        each = res.get("real_speed_steps_each", {})
        if each:
            line += " (RMS " + ", ".join(f"{k} {v['rms_mps2']:.2f}" for k, v in each.items() if v.get("n")) + ")"
    return line


def format_table(res: dict) -> str:
    lines = [f"route from GNSS (true length {res['true_length_m']:.1f} m; labels of the "
             f"{res['n_train']} training drives, at 1 s steps within 5 s of a fix)",
             f"{'reference drives':>17s} {'length m':>10s} {'error %':>8s} {'label median m':>15s} "
             f"{'label p95 m':>12s} {'labels':>7s}"]
    for k, r in res["routes"].items():
        lines.append(f"{k:>17s} {r['length_m']:10.1f} {r['length_error_pct']:+8.2f} "
                     f"{r['label_error_median_m']:15.2f} {r['label_error_p95_m']:12.2f} {r['n_labels']:7d}")
    line = f"GNSS second difference (median, 1 Hz fixes): simulated {res['sim_second_difference_mps2']:.2f} m/s²"
    if "real_second_difference_mps2" in res:
        per = ", ".join(f"{k} {v:.2f}" for k, v in res["real_second_difference_mps2"].items())
        line += f"; real {res['real_second_difference_median_mps2']:.2f} m/s² (median of {per})"
    lines.append(line)
    steps = speed_steps_line(res)
    if steps:
        lines.append(steps)
    return "\n".join(lines)
