"""Dead reckoning on real phyphox car recordings, checked against their own GNSS.

No real recording of repeated drives exists here, so the segmentors cannot be tested on real
data; the inertial half of the library can. For each recording the route is its own GNSS
track (:meth:`fusion.Route.from_gnss`), the reference distance along it comes from the fixes
(:meth:`fusion.Route.distance_along`), and the reference speed is the phone's GNSS speed.
The dead reckoning sees the accelerometer and gyroscope only, starting at the first GNSS
position with the track's direction there.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

import strapdown as sd
from strapdown.speed_filter import UNKNOWN_SPEED_SD

from ..estimators.baselines import free_inertial_track, level_frame_dr_track
from ..evaluate import MOVING_MPS
from ..io.phyphox import read_phyphox
from ..io.recording import degrade
from ..route import Route

__all__ = ["evaluate_recording", "run", "format_table", "degrade"]


def evaluate_recording(path, *, rate_hz: float | None = None, lowpass_hz: float | None = None,
                       wheelbase_prior: tuple | None = None, front_end: bool = False) -> dict:
    """Figures of the three dead reckonings on one recording with GNSS (optionally degraded,
    see :func:`fusion.io.recording.degrade`; with ``wheelbase_prior`` the along-route one reads the axle echo).

    ``front_end``: the along-route figures are those of the speed that ``locate`` and
    :class:`fusion.OnlineLocator` run (:func:`fusion.frontend.front_end_speed`: the streaming
    dead reckoning at the phone's rate, its mounting from the first ``warmup_s`` of samples),
    not of the batch :func:`strapdown.along_route_dead_reckoning` with the whole recording's
    mounting; its stops are not reported (NaN)."""
    rec = degrade(read_phyphox(path), rate_hz, lowpass_hz)
    if rec.gnss is None:
        raise ValueError(f"{path}: no Location.csv, nothing to check the dead reckoning against")
    route = Route.from_gnss(rec, name=Path(path).name)
    g = rec.gnss
    t_imu0, t_imu1 = rec.imu_span_s
    ok = g.valid()
    t0, t1 = max(t_imu0, g.time_s[ok][0]), min(t_imu1, g.time_s[ok][-1])
    t = np.arange(t0, t1, 1.0)
    s_ref = route.distance_along(rec, t)
    rec = rec.slice(t0, t1)
    if front_end:
        from ..frontend import front_end_speed
        from ..positioner import PositionerConfig

        dr = None                                   # no stops to report, nor a mounting
        sp = front_end_speed(rec, PositionerConfig().warmup_s, None, wheelbase_prior)
        if sp is None:
            raise ValueError(f"{path}: the front end finds no mounting")
        dr_t, dr_v, dr_sd, dr_d = sp.time_s, sp.speed_mps, sp.speed_sd_mps, sp.distance_m()
    else:
        imu = rec.aligned(min(50.0, rec.accel_rate_hz))
        dr = sd.along_route_dead_reckoning(imu.time_s, imu.accel_b, imu.gyro_b, wheelbase_prior=wheelbase_prior)
        dr_t, dr_v, dr_sd, dr_d = dr.time_s, dr.speed_mps, dr.speed_sd_mps, dr.distance_m
    s_dr = s_ref[0] + np.interp(t, dr_t, dr_d) - np.interp(t0, dr_t, dr_d)
    v_dr = np.interp(t, dr_t, dr_v)
    gs = np.interp(t, g.time_s[np.isfinite(g.speed_mps)], g.speed_mps[np.isfinite(g.speed_mps)]) \
        if np.isfinite(g.speed_mps).sum() > 1 else np.full_like(t, np.nan)
    sd_dr = np.interp(t, dr_t, dr_sd)
    known = sd_dr < UNKNOWN_SPEED_SD
    have = np.isfinite(gs)
    still_ref, moving = have & (gs < STILL_MPS), have & (gs >= STILL_MPS)
    nan = float("nan")
    if dr is not None:
        # the stops the filter believed, and the detector's own flags, against GNSS speed < STILL_MPS
        applied = np.interp(t, dr.time_s, dr.stationary.astype(float)) > 0.5
        detected = np.interp(t, dr.time_s, dr.detected.astype(float)) > 0.5
        stops = {"stationary_share": float(np.mean(dr.stationary)),
                 "mounting_yaw_deg": float(np.degrees(dr.mounting.yaw_rad)), "mounting_method": dr.mounting.method,
                 "stationary_agreement": float(np.mean(applied[have] == still_ref[have])) if have.any() else nan,
                 "moving_called_stationary": float(np.mean(applied[moving])) if moving.any() else nan,
                 "moving_detected_still": float(np.mean(detected[moving])) if moving.any() else nan}
    else:
        stops = {"stationary_share": nan, "mounting_yaw_deg": nan, "mounting_method": "front end",
                 "stationary_agreement": nan, "moving_called_stationary": nan, "moving_detected_still": nan}
    e_ref, n_ref = route.enu_at(s_ref)
    lv = level_frame_dr_track(rec, route, t, s0_m=float(s_ref[0]))
    fi = free_inertial_track(rec, route, t, s0_m=float(s_ref[0]))
    dist = float(s_ref[-1] - s_ref[0])
    err = s_dr - s_ref
    return {
        "recording": Path(path).name, "duration_s": float(t1 - t0), "distance_m": dist,
        "gnss_speed_median_mps": float(np.nanmedian(gs)),
        "dr_speed_median_mps": float(np.median(v_dr)),
        "speed_rms_error_mps": float(np.sqrt(np.nanmean((v_dr - gs) ** 2))),
        "along_mean_abs_error_m": float(np.mean(np.abs(err))),
        "along_final_error_m": float(err[-1]),
        "along_final_error_pct": float(100 * err[-1] / max(dist, 1.0)),
        "level_dr_mean_m": float(np.mean(np.hypot(lv.east_m - e_ref, lv.north_m - n_ref))),
        "free_ins_mean_m": float(np.mean(np.hypot(fi.east_m - e_ref, fi.north_m - n_ref))),
        "distance_ratio": float((s_dr[-1] - s_dr[0]) / max(dist, 1.0)),
        "gnss_stationary_share": float(np.mean(gs[np.isfinite(gs)] < STILL_MPS)) if np.isfinite(gs).any() else nan,
        **stops,
        "gnss_stationary_s": float(np.sum(still_ref)),
        # RMS of the speed error over its own sigma while moving: 1 when the sigma is honest
        # (over the samples whose speed the dead reckoning knows: an sd of UNKNOWN_SPEED_SD says it does not)
        "speed_z_rms": float(np.sqrt(np.mean(((v_dr - gs) / sd_dr)[moving & known] ** 2)))
        if (moving & known).any() else float("nan"),
        "speed_unknown_share": float(np.mean(~known[moving])) if moving.any() else float("nan"),
    }


#: GNSS speed below which the vehicle counts as standing (the issue's definition), m/s: the
#: simulated campaigns' speed calibration counts a window as moving from the same speed
STILL_MPS = MOVING_MPS

#: (label, rate_hz, lowpass_hz): the native rate, lower rates, and smooth pre-filtered data
VARIANTS = (("native", None, None), ("50 Hz", 50.0, None), ("25 Hz", 25.0, None), ("10 Hz", 10.0, None),
            ("10 Hz, 2 Hz low-pass", 10.0, 2.0), ("10 Hz, 1 Hz low-pass", 10.0, 1.0))
#: the same with the axle echo (:mod:`strapdown.axle_echo`), its wheelbase learned from the
#: other recordings' GNSS speed (leave one out: as a user's earlier drives of the same car would)
ECHO_VARIANTS = (("native, axle echo", None, None), ("50 Hz, axle echo", 50.0, None))
#: the speed ``locate`` runs (the streaming front end, its mounting from the first 60 s of
#: samples); also on smooth low-rate input (a 10 Hz logger's pre-filtered output), where a
#: drive that sets off rolling has no speed until a turn or a stop tells it
FRONT_END_VARIANTS = (("native, front end", None, None), ("10 Hz, front end", 10.0, None),
                      ("10 Hz, 1 Hz low-pass, front end", 10.0, 1.0), ("native, front end, axle echo", None, None))


def recording_wheelbase(path) -> tuple | None:
    """The axle echo's wheelbase in one recording against its own GNSS speed
    (:func:`fusion.speed_scale.learn_wheelbase` on that recording alone), or None."""
    from ..speed_scale import learn_wheelbase

    return learn_wheelbase([read_phyphox(path)])


def leave_one_out_wheelbases(paths) -> dict:
    """For each recording, the wheelbase prior (mean, sd) from all the others' estimates
    (sd: their spread, at least 3 cm), or None where fewer than two others have one."""
    est = {Path(p).name: recording_wheelbase(p) for p in paths}
    out = {}
    for name in est:
        others = np.array([e[0] for n, e in est.items() if n != name and e is not None])
        out[name] = (float(others.mean()), max(float(others.std()), 0.03)) if others.size >= 2 else None
    return {"own": {n: (None if e is None else e[0]) for n, e in est.items()}, "prior": out}


def run_variants(root) -> dict:
    """Distance ratio (dead-reckoned / GNSS) and speed RMS error per recording and variant."""
    root = Path(root)
    out = {}
    paths = sorted(q for q in root.iterdir() if q.is_dir() or q.suffix == ".zip")
    wb = leave_one_out_wheelbases(paths)
    out["_wheelbase"] = wb
    for label, rate, lp in VARIANTS + ECHO_VARIANTS + FRONT_END_VARIANTS:
        rows = []
        echo = label.endswith("axle echo")       # (ECHO_VARIANTS and the front end's echo row)
        fe = label in {v[0] for v in FRONT_END_VARIANTS}
        for p in paths:
            prior = wb["prior"].get(p.name) if echo else None
            if echo and prior is None:
                continue
            try:
                r = evaluate_recording(p, rate_hz=rate, lowpass_hz=lp, wheelbase_prior=prior, front_end=fe)
            except ValueError:
                continue
            rows.append({k: r[k] for k in ("recording", "distance_ratio", "speed_rms_error_mps", "stationary_share",
                                           "gnss_stationary_share", "stationary_agreement",
                                           "moving_called_stationary", "moving_detected_still",
                                           "speed_z_rms", "speed_unknown_share")})
        out[label] = rows
    return out


def format_variants(res: dict) -> str:
    wb = res.get("_wheelbase")
    res = {k: v for k, v in res.items() if not k.startswith("_")}
    names = [r["recording"] for r in next(iter(res.values()))]
    lines = ["| variant | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 1)]
    def _z(r):
        u = r.get("speed_unknown_share", 0.0)
        z = "-" if not np.isfinite(r["speed_z_rms"]) else f"{r['speed_z_rms']:.2f}"
        return z + (f" ({100 * u:.0f} % unknown)" if u and u >= 0.005 else "")

    def cells(rows, fmt):
        by = {r["recording"]: r for r in rows}     # a variant may lack a recording (no wheelbase)
        return " | ".join(fmt(by[n]) if n in by else "-" for n in names)

    for label, rows in res.items():
        lines.append(f"| {label} | " + cells(rows, lambda r: f"{r['distance_ratio']:.2f} "
                                                         f"({r['speed_rms_error_mps']:.1f} m/s)") + " |")
    lines.append("dead-reckoned distance / GNSS distance (speed RMS error against the GNSS speed)")
    if wb is not None:
        lines.append("axle echo: the wheelbase each recording shows against its own GNSS speed, m: "
                     + ", ".join(f"{n} {'-' if v is None else f'{v:.2f}'}" for n, v in wb["own"].items())
                     + "; each recording's echo rows use the mean of the others' (leave one out)")
    lines += ["", "| variant | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 1)]
    for label, rows in res.items():
        lines.append(f"| {label} | " + cells(rows, lambda r: (
            f"{100 * r['stationary_agreement']:.1f} % / {100 * r['moving_called_stationary']:.1f} % "
            f"({100 * r['moving_detected_still']:.1f} %) / {_z(r)}"
            if np.isfinite(r['stationary_agreement']) else f"- / {_z(r)}")) + " |")
    lines.append(f"stationary agreement with GNSS speed < {STILL_MPS} m/s / moving time given a zero-velocity "
                 "update (moving time the detector alone calls still) / RMS(speed error / its sigma) while moving "
                 "and known (the share of the moving time whose speed is unknown: an sd of 30 m/s or more); "
                 "the rows above the front end's are the batch dead reckoning (the whole recording's mounting), "
                 "the front end's rows the speed that locate runs (its stops not reported)")
    return "\n".join(lines)


def run(root) -> list[dict]:
    """Every recording folder under ``root`` that has a GNSS track."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such folder of phyphox recordings")
    out = []
    for p in sorted(q for q in root.iterdir() if q.is_dir() or q.suffix == ".zip"):
        try:
            out.append(evaluate_recording(p))
        except ValueError as exc:  # a recording without GNSS: say so and go on
            out.append({"recording": p.name, "skipped": str(exc)})
    return out


def format_table(rows: list[dict]) -> str:
    head = ("| recording | s | GNSS m | GNSS / DR median speed m/s | speed RMS err m/s | along-route DR: "
            "mean abs m, final m (%) | level-frame DR mean m | free INS mean m | mounting | GNSS still s |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        if "skipped" in r:
            lines.append(f"| {r['recording']} | skipped: {r['skipped']} |")
            continue
        lines.append(
            f"| {r['recording']} | {r['duration_s']:.0f} | {r['distance_m']:.0f} | "
            f"{r['gnss_speed_median_mps']:.1f} / {r['dr_speed_median_mps']:.1f} | {r['speed_rms_error_mps']:.2f} | "
            f"{r['along_mean_abs_error_m']:.0f}, {r['along_final_error_m']:+.0f} ({r['along_final_error_pct']:+.1f} %) | "
            f"{r['level_dr_mean_m']:.0f} | {r['free_ins_mean_m']:.0f} | {r['mounting_method']} | "
            f"{r['gnss_stationary_s']:.0f} |")
    return "\n".join(lines)
