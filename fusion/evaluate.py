"""Evaluate estimators on simulated drives with truth: the numbers the pipeline and the
benchmark report."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .estimators.baselines import (along_route_dr_track, constant_speed_track, free_inertial_track,
                                   level_frame_dr_track, speed_profile_track)
from .frontend import window_means
from .metrics import distance_errors
from .positioner import RoutePositioner

__all__ = ["ESTIMATORS", "DriveResult", "evaluate_drives", "summarise", "segmentor_calibration"]

#: Estimators in report order, with their labels.
ESTIMATORS = {
    "free_ins": "strapdown INS, free (3-D)",
    "level_dr": "paper's dead reckoning (level frame)",
    "along_dr": "along-route dead reckoning (ZUPT + NHC)",
    "const_speed": "constant speed (training drives' mean)",
    "profile": "route's speed profile alone",
    "raw": "segmentor alone (midpoint)",
    "paper": "paper's logic L (midpoint)",
    "hmm": "segment HMM (midpoint)",
    "vibration": "road profile + DR, no segmentor",
    "fused": "hmm+kf: joint filter (ours)",
    "smoothed": "ours, smoothed (forward-backward)",
    "online": "ours, online (causal, real time)",
}


@dataclass
class DriveResult:
    drive_id: str
    time_s: np.ndarray
    s_true: np.ndarray
    errors: dict = field(default_factory=dict)     # estimator -> (n,) 2-D error, m
    accuracy: dict = field(default_factory=dict)   # estimator -> (acc, acc2)
    track: object = None
    seg_true: np.ndarray | None = None              # true segment per window
    within_2sd: np.ndarray | None = None            # fused estimate within 2 sigma of the truth
    within_q90: np.ndarray | None = None            # truth within the fused 5-95 % quantiles
    #: the front end's dead-reckoned speed over each step (from the last window's centre to
    #: this one's) against the true mean speed there, and its sd (windows where the vehicle moves, as :func:`front_end_speed_calibration` takes them)
    speed_error: np.ndarray | None = None
    speed_sd: np.ndarray | None = None


def evaluate_drives(positioner: RoutePositioner, drives, *, baselines: bool = True,
                    online: bool = True, progress: bool = False, n_jobs: int = 1,
                    scheduler: str | None = None) -> list[DriveResult]:
    """``drives``: iterable of (drive_id, recording, truth) with truth.time_s, truth.s_m.

    ``n_jobs`` / ``scheduler``: where the drives are located (:func:`fusion.parallel.parallel_map`);
    the results do not depend on it."""
    from .parallel import parallel_map

    return parallel_map(_evaluate_one, drives, shared=(positioner, baselines, online), n_jobs=n_jobs,
                        scheduler=scheduler, progress=progress, desc="locating")


def _evaluate_one(shared, drive) -> DriveResult:
    """Every estimator on one drive with truth."""
    positioner, baselines, online = shared
    did, rec, truth = drive
    route = positioner.route
    n = positioner.config.n_segments
    positioner._check_on_route(rec)
    inp = positioner._inputs(rec)
    tk = positioner._run(*inp, source=rec.source, smooth=True)      # = locate(rec, smooth=True)
    s_true = np.interp(tk.time_s, truth.time_s, truth.s_m)
    seg_true = route.segment_of(s_true, n)
    r = DriveResult(did, tk.time_s, s_true, track=tk, seg_true=seg_true)
    r.within_2sd = np.abs(tk.s_mean_m - s_true) <= 2.0 * tk.s_sd_m     # the band is about the mean
    r.within_q90 = (tk.s_q05_m <= s_true) & (s_true <= tk.s_q95_m)
    v_true = getattr(truth, "speed_mps", None)
    if v_true is not None:
        # the true speed averaged over each step, as the front end averages its own: from the
        # last window's centre to this one's (the first window: from its start)
        half = 0.5 * positioner.config.preprocess.window_s
        starts = np.concatenate([tk.time_s[:1] - half, tk.time_s[:-1]])
        v_win = window_means(truth.time_s, v_true, starts, tk.time_s)
        moving = v_win >= MOVING_MPS
        r.speed_error, r.speed_sd = (inp[2] - v_win)[moving], inp[3][moving]
    for k in ("raw", "paper", "hmm", "fused", "smoothed"):
        s_est = tk.s_of(k)
        r.errors[k] = distance_errors(route, s_est, s_true)
        seg = route.segment_of(s_est, n) if k in ("fused", "smoothed") else \
            {"raw": tk.segment_raw, "paper": tk.segment_paper, "hmm": tk.segment_hmm}[k]
        r.accuracy[k] = (float(np.mean(seg == seg_true)), float(np.mean(np.abs(seg - seg_true) <= 1)))
    if getattr(positioner, "vibration_map_", None) is not None and positioner.config.joint.vibration_gain > 0:
        # the same filter with the segmentor silenced (its probabilities = the class prior)
        flat = np.tile(positioner.class_prior_, (inp[1].shape[0], 1))
        tv = positioner._run(inp[0], flat, inp[2], inp[3], inp[4])
        r.errors["vibration"] = distance_errors(route, tv.s_m, s_true)
    if online:
        from .online import OnlineLocator

        # the phone's own rate, as batch P takes it: resampling down without a low-pass
        # would alias road vibration into the 0-10 Hz band P keeps
        rate = float(1.0 / np.median(np.diff(rec.accel_time_s)))
        imu = rec.aligned(rate)
        loc = OnlineLocator(positioner, rate, t0_s=float(imu.time_s[0]))
        step = int(rate)  # one-second chunks, as a phone would deliver them
        fixes = []
        for i in range(0, imu.time_s.size, step):
            fixes += loc.push(imu.accel_b[i:i + step], imu.gyro_b[i:i + step])
        fixes += loc.flush()
        t_on = np.array([f.time_s for f in fixes])
        s_on = np.array([f.s_m for f in fixes])
        r.errors["online"] = distance_errors(route, s_on, np.interp(t_on, truth.time_s, truth.s_m))
        seg_on = route.segment_of(s_on, n)
        seg_t = route.segment_of(np.interp(t_on, truth.time_s, truth.s_m), n)
        r.accuracy["online"] = (float(np.mean(seg_on == seg_t)), float(np.mean(np.abs(seg_on - seg_t) <= 1)))
    prof = getattr(positioner, "speed_profile_", None)
    if prof is not None and positioner.config.start == "start":
        r.errors["const_speed"] = distance_errors(
            route, constant_speed_track(tk.time_s, prof.mean_speed_mps, route.length_m), s_true)
        r.errors["profile"] = distance_errors(route, speed_profile_track(tk.time_s, prof, route.length_m), s_true)
    if baselines:
        e, nn = route.enu_at(s_true)
        fi = free_inertial_track(rec, route, tk.time_s)
        r.errors["free_ins"] = np.hypot(fi.east_m - e, fi.north_m - nn)
        lv = level_frame_dr_track(rec, route, tk.time_s)
        r.errors["level_dr"] = np.hypot(lv.east_m - e, lv.north_m - nn)
        ad = along_route_dr_track(rec, route, tk.time_s, scale=getattr(positioner, "speed_scale_", 1.0),
                                  wheelbase_prior=positioner.wheelbase_prior())
        r.errors["along_dr"] = distance_errors(route, ad.s_m, s_true)
    return r


def summarise(results: list[DriveResult]) -> dict:
    """Per estimator: mean and max 2-D error over all windows of all drives, and accuracy."""
    summary = {}
    for k in ESTIMATORS:
        errs = [r.errors[k] for r in results if k in r.errors]
        if not errs:
            continue
        e = np.concatenate(errs)
        row = {"label": ESTIMATORS[k], "mean_m": float(e.mean()), "median_m": float(np.median(e)),
               "p95_m": float(np.percentile(e, 95)), "max_m": float(e.max()), "n_windows": int(e.size)}
        accs = [r.accuracy[k] for r in results if k in r.accuracy]
        if accs:
            w = np.array([r.errors[k].size for r in results if k in r.accuracy], float)
            row["acc"] = float(np.average([a[0] for a in accs], weights=w))
            row["acc2"] = float(np.average([a[1] for a in accs], weights=w))
        if k == "fused":
            cov = [r.within_2sd for r in results if r.within_2sd is not None]
            if cov:
                row["within_2sd"] = float(np.mean(np.concatenate(cov)))
            q90 = [r.within_q90 for r in results if r.within_q90 is not None]
            if q90:
                row["within_q90"] = float(np.mean(np.concatenate(q90)))
        summary[k] = row
    return summary


#: a window whose true mean speed is at least this counts as moving, m/s (the GNSS speed
#: below which the real-export benchmark counts a car as standing, ``fusion.benchmark.real_dr``)
MOVING_MPS = 0.3


def front_end_speed_calibration(results: list[DriveResult]) -> dict:
    """The front end's dead-reckoned speed on the moving windows of the drives, against the
    truth: its RMS error, RMS(error / sd) (1 for an honest sd; the goal is 0.7-1.4), the
    median sd, and the share of windows where the speed is unknown (the sd of
    :data:`strapdown.speed_filter.UNKNOWN_SPEED_SD` or more: no mounting sign yet, no reading
    of its level yet, an sd grown that far, or no dead reckoning at all, whose speed reads 0). The unknown windows count in the error, not in
    z. Empty without true speeds."""
    from strapdown.speed_filter import UNKNOWN_SPEED_SD

    rs = [r for r in results if r.speed_error is not None]
    if not rs or not sum(r.speed_error.size for r in rs):
        return {}
    e = np.concatenate([r.speed_error for r in rs])
    sd = np.concatenate([r.speed_sd for r in rs])
    known = sd < UNKNOWN_SPEED_SD
    z = e[known] / sd[known]
    per = {}
    for r in rs:
        k = r.speed_sd < UNKNOWN_SPEED_SD
        if k.any():
            per[r.drive_id] = float(np.sqrt(np.mean((r.speed_error[k] / r.speed_sd[k]) ** 2)))
    return {"rms_error_mps": float(np.sqrt(np.mean(e ** 2))),
            "z_rms": float(np.sqrt(np.mean(z ** 2))) if z.size else float("nan"),
            "z_rms_per_drive": per, "median_sd_mps": float(np.median(sd)),
            "unknown_share": float(np.mean(~known)), "n_windows": int(e.size)}


def format_front_end_speed(spc: dict) -> str:
    """One sentence of :func:`front_end_speed_calibration`'s figures (the pipeline's report
    and docs/RESULTS.md)."""
    per = spc.get("z_rms_per_drive") or {}
    rng = f"; per drive {min(per.values()):.2f}-{max(per.values()):.2f}" if per else ""
    return (f"The front end's dead-reckoned speed on the {spc['n_windows']} moving test windows: RMS error "
            f"{spc['rms_error_mps']:.2f} m/s, RMS(error / σ) {spc['z_rms']:.2f} (1 if its σ were honest; goal "
            f"0.7-1.4{rng}), median σ {spc['median_sd_mps']:.2f} m/s; speed unknown (no mounting sign or "
            f"no reading of its level yet, or an sd of 30 m/s or more) in {100 * spc['unknown_share']:.1f} % of them.")


def segmentor_calibration(results: list[DriveResult], n_bins: int = 15) -> dict:
    """How well the segmentor's probabilities on the test windows match its accuracy:
    expected calibration error, mean confidence, accuracy and the mean log-likelihood of the
    true segment (the HMM consumes these probabilities, so their calibration matters)."""
    from segmentors.calibration import expected_calibration_error

    rs = [r for r in results if r.seg_true is not None and r.track is not None]
    if not rs:
        return {}
    P = np.concatenate([r.track.proba for r in rs])
    y = np.concatenate([r.seg_true for r in rs])
    p_true = P[np.arange(y.size), y]
    return {"ece": expected_calibration_error(P, y, n_bins), "mean_confidence": float(P.max(axis=1).mean()),
            "accuracy": float(np.mean(P.argmax(axis=1) == y)),
            "mean_log_p_true": float(np.mean(np.log(np.maximum(p_true, 1e-12)))), "n_windows": int(y.size)}
