"""The main job: simulate, train, locate, report (``bash scripts/main.sh`` runs it).

    python -m fusion.pipeline [--scenario car] [--segmentor forest|cnn] [--out runs/NAME]

1. simulate the scenario's campaign (cached under ``.cache/sim``);
2. build the route from the training drives' GNSS, label their windows from their GNSS,
   train the segmentor, tune on the validation drives against their GNSS, as a user of the
   API or the CLI would (``--truth-labels``: the simulator's true route and exact labels
   instead, an oracle row); save the positioner and load it back — the evaluation runs on
   the reloaded model;
3. locate every test drive with each estimator: free strapdown INS, the paper's dead
   reckoning, along-route dead reckoning, the segmentor alone, the paper's logic L, the
   segment-level HMM, and the joint filter over position and speed (and its smoothed form);
4. report: a table on the terminal, ``report.md`` and ``report.json``, and plots.

Errors are always measured against the simulator's truth, expressed along the positioner's
own route (the truth's positions projected on it), so that a route built from GNSS is judged
by where it places the vehicle, not by its own length.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from .benchmark.machine import describe
from .evaluate import (evaluate_drives, format_front_end_speed, front_end_speed_calibration,
                       segmentor_calibration, summarise)
from .parallel import check_scheduler
from .positioner import RoutePositioner
from .speed_scale import axle_echo_summary
from .tuning import tuning_line
from .io.recording import degrade
from .route import Route
from .report import format_summary, plot_drive, plot_error_cdf, plot_vibration_map
from .sim import SCENARIOS, make_campaign

#: segments per scenario: the paper's best (40 for the car, 14 for the scooter's CNN)
N_SEGMENTS = {"car": 40, "car-quick": 12, "scooter": 14, "scooter-quick": 6}


def truth_on_route(truth, route: Route):
    """The simulator's truth expressed along ``route``: its positions projected on it."""
    from .sim.drive import DriveTruth

    s = route.project(truth.lat_deg, truth.lon_deg, continuous=True, dt_s=0.1).s_m
    return DriveTruth(truth.time_s, s, truth.lat_deg, truth.lon_deg, truth.speed_mps)


def train_from_gnss(scenario: str, cache, seed: int = 0, *, progress: bool = True):
    """(campaign, positioner) as a user would train on a scenario: the route and the labels
    from the training drives' GNSS, the forest, tuned on the validation drives (the
    benchmarks that need a trained model and not the pipeline's report: delay, recovery)."""
    from segmentors import ForestSegmentor

    camp = make_campaign(scenario, cache, seed=seed, n_jobs=-1, progress=progress)
    recs = [camp.recording(d) for d in camp.split("train")]
    route = Route.from_gnss(recs, name=f"{scenario} (from GNSS)")
    pos = RoutePositioner(route, ForestSegmentor(n_jobs=-1, random_state=seed),
                          n_segments=N_SEGMENTS.get(scenario, 40))
    pos.fit(recs, progress=progress)
    val = camp.split("val")
    if val:
        pos.tune([camp.recording(d) for d in val], progress=progress)
    return camp, pos


def make_segmentor(kind: str, *, epochs: int | None, seed: int, quick: bool):
    from segmentors import CNNSegmentor, ForestSegmentor

    if kind == "forest":
        return ForestSegmentor(n_jobs=-1, random_state=seed)
    if kind == "cnn":
        if quick:
            return CNNSegmentor.quick(random_state=seed, epochs=epochs or 8, early_stopping=True, patience=5,
                                      progress=True)
        return CNNSegmentor(random_state=seed, epochs=epochs or 200, early_stopping=True, patience=30)
    raise ValueError(f"segmentor must be 'forest' or 'cnn' (got {kind!r})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fusion.pipeline", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="car", choices=sorted(SCENARIOS))
    ap.add_argument("--segmentor", default="forest", choices=["forest", "cnn"])
    ap.add_argument("--segments", type=int, default=None, help="number of segments (default per scenario)")
    ap.add_argument("--epochs", type=int, default=None, help="CNN epochs")
    ap.add_argument("--cnn-quick", action="store_true", help="narrow CNN (the tests' configuration)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", default=".cache/sim", help="where simulated campaigns are kept")
    ap.add_argument("--out", default=None, help="output folder (default runs/<scenario>-<segmentor>)")
    ap.add_argument("--jobs", type=int, default=-1, help="parallel processes for the simulation and for locating "
                                                         "the test drives (-1: one per CPU)")
    ap.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="simulate and locate on a dask.distributed cluster: its scheduler's address, or "
                         "'local:N' for a LocalCluster of N workers (pip install 'vibroloc[cluster]')")
    ap.add_argument("--no-baselines", action="store_true", help="skip the dead-reckoning baselines")
    ap.add_argument("--no-tune", action="store_true", help="keep the HMM's default emission power")
    ap.add_argument("--unseen-vehicles", type=int, default=0, metavar="K",
                    help="test on every drive of the last K vehicles and train on the others only")
    ap.add_argument("--model", default=None, help="evaluate this saved positioner instead of training one")
    ap.add_argument("--axle-echo", choices=["auto", "on", "off"], default=None, metavar="{auto,on,off}",
                    help="the dead reckoning reads the axle echo, its wheelbase learned from the training drives: "
                         "'auto' (the default) where they agree on one wheelbase (one vehicle), 'on' with their "
                         "mean whatever their spread, 'off' never; with --model, 'off' drops a saved model's echo")
    ap.add_argument("--truth-labels", action="store_true",
                    help="oracle: the true route and the simulator's exact labels (default: route and "
                         "labels from the drives' GNSS, as a user gets them)")
    ap.add_argument("--resample-hz", type=float, default=None, metavar="HZ",
                    help="resample every drive's IMU to this rate first (training, tuning and test "
                         "drives alike), as a lesser phone or logger records")
    ap.add_argument("--lowpass-hz", type=float, default=None, metavar="HZ",
                    help="low-pass every drive's IMU at this frequency first (smooth, pre-filtered data)")
    a = ap.parse_args(argv)
    for name in ("resample_hz", "lowpass_hz"):
        x = getattr(a, name)
        if x is not None and not (np.isfinite(x) and x > 0):
            ap.error(f"--{name.replace('_', '-')} must be a positive number of Hz (got {x!r})")
    out = Path(a.out or f"runs/{a.scenario}-{a.segmentor}" + ("-truth" if a.truth_labels else "")
               + (f"-{a.resample_hz:g}hz" if a.resample_hz else "") + (f"-lp{a.lowpass_hz:g}" if a.lowpass_hz else ""))
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    timings = {}

    print(f"[1/4] simulating the '{a.scenario}' campaign (cached in {a.cache})", flush=True)
    t0 = time.perf_counter()
    try:
        scheduler = check_scheduler(a.scheduler)
    except ValueError as exc:
        ap.error(str(exc))
    camp = make_campaign(a.scenario, a.cache, seed=a.seed, n_jobs=a.jobs, scheduler=scheduler)
    timings["simulate_s"] = time.perf_counter() - t0
    train, val, test = camp.split("train"), camp.split("val"), camp.split("test")
    if a.unseen_vehicles:
        # generalisation: the last K vehicles are never trained or tuned on; all their drives are tested
        vehicles = sorted({d.vehicle for d in camp.drives})
        if not 0 < a.unseen_vehicles < len(vehicles):
            raise SystemExit(f"--unseen-vehicles must lie in 1..{len(vehicles) - 1} (the campaign has "
                             f"{len(vehicles)} vehicles)")
        held = set(vehicles[-a.unseen_vehicles:])
        train = [d for d in train if d.vehicle not in held]
        val = [d for d in val if d.vehicle not in held]
        test = [d for d in camp.drives if d.vehicle in held]
        print(f"      unseen vehicles {sorted(held)}: {len(test)} test drives; training on the other "
              f"{len(vehicles) - len(held)}")
    print(f"      {camp.root}: {len(camp.drives)} drives, route {camp.route.length_m:.0f} m; "
          f"{len(train)} train, {len(val)} val, {len(test)} test")

    n_seg = a.segments or N_SEGMENTS.get(a.scenario, 40)
    labels = "truth" if a.truth_labels else "gnss"
    print(f"[2/4] training the {a.segmentor} segmentor on {len(train)} drives, {n_seg} segments, labels from "
          + ("the simulator's truth (oracle)" if a.truth_labels else "their GNSS"), flush=True)
    t0 = time.perf_counter()
    def recording(d):
        return degrade(camp.recording(d), a.resample_hz, a.lowpass_hz)

    degraded = ", ".join(x for x in (f"low-passed at {a.lowpass_hz:g} Hz" if a.lowpass_hz else "",
                                     f"resampled to {a.resample_hz:g} Hz" if a.resample_hz else "") if x)
    if degraded:
        print(f"      every drive's IMU {degraded}")
    train_recs = [recording(d) for d in train]
    # the validation drives serve twice (the CNN's early stopping, then tuning): read them once
    val_recs = [recording(d) for d in val]
    val_truths = [camp.truth(d) for d in val] if a.truth_labels else None
    train_truths = [camp.truth(d) for d in train] if a.truth_labels else None
    if a.model:
        pos = RoutePositioner.load(a.model)
        route = pos.route
        seg = pos.segmentor
        n_seg = pos.config.n_segments
        a.segmentor = {"CNNSegmentor": "cnn", "ForestSegmentor": "forest"}.get(type(seg).__name__, a.segmentor)
        if a.axle_echo is not None:     # ('on' and 'auto' cannot add a wheelbase the model was not fit with)
            from dataclasses import replace

            pos.config = replace(pos.config, axle_echo=a.axle_echo)
        print(f"      (not trained: loaded {a.model}, a {type(seg).__name__} with {n_seg} segments)")
    else:
        if a.truth_labels:
            route = camp.route
        else:
            route = Route.from_gnss(train_recs, name=f"{a.scenario} (from GNSS)")
            print(f"      route from the {len(train_recs)} training drives' GNSS: {route.length_m:.1f} m "
                  f"(true route {camp.route.length_m:.1f} m)")
        seg = make_segmentor(a.segmentor, epochs=a.epochs, seed=a.seed, quick=a.cnn_quick)
        from .positioner import PositionerConfig

        pos = RoutePositioner(route, seg, n_segments=n_seg, config=PositionerConfig(axle_echo=a.axle_echo or "auto"))
        pos.fit(train_recs, train_truths, val_recordings=val_recs, val_truths=val_truths, progress=True)
    timings["train_s"] = time.perf_counter() - t0
    if val and not a.no_tune:
        print(f"      tuning the HMM's emission power and the speed floor on the {len(val)} validation drives",
              flush=True)
        table = pos.tune(val_recs, val_truths, progress=True)
        print("      mean error (m) by emission power x speed floor: "
              + ", ".join(f"{p:g}x{f:g}: {v:.0f}" for (p, f), v in table.items())
              + f" -> {pos.config.hmm.emission_power:g} x {pos.config.joint.speed_sd_floor:g} m/s")
        print(f"      chosen: {tuning_line(pos.tuning_)}")
    echo = axle_echo_summary(pos)        # (the training drives' wheelbases are not in the model file)
    print(f"      {echo['sentence']}")
    model_dir = pos.save(out / "model", overwrite=True)  # the run folder is the pipeline's own
    # the route too is the one read back (route.csv keeps 8 decimals of a degree, about 1 mm),
    # so that the figures are those of the model a user loads, whichever machine runs them
    true_route = route is camp.route
    pos = RoutePositioner.load(model_dir)
    route = pos.route
    print(f"      saved and reloaded {model_dir}")
    extra = {"tuning": getattr(pos, "tuning_", None)}
    if hasattr(seg, "tree_depths_"):
        extra["tree_depths"] = seg.tree_depths_
        print(f"      tree depths: mean {seg.tree_depths_['mean']:.1f}, min {seg.tree_depths_['min']}, "
              f"max {seg.tree_depths_['max']}")
    if getattr(seg, "calibration_", None):
        extra["calibration"] = seg.calibration_
        c = seg.calibration_
        print(f"      calibration on {c['n_val']} val windows: T = {c['temperature']:.2f}, "
              f"ECE {c['ece_before']:.3f} -> {c['ece_after']:.3f}")

    print(f"[3/4] locating {len(test)} test drives", flush=True)
    t0 = time.perf_counter()
    results = evaluate_drives(pos, [(d.drive_id, recording(d), truth_on_route(camp.truth(d), route))
                                    for d in test],
                              baselines=not a.no_baselines, progress=True, scheduler=scheduler,
                              n_jobs=1 if scheduler else min(a.jobs if a.jobs > 0 else 2, len(test)))
    timings["locate_s"] = time.perf_counter() - t0
    summary = summarise(results)
    cal = segmentor_calibration(results)
    extra["test_calibration"] = cal
    spc = front_end_speed_calibration(results)
    extra["front_end_speed"] = spc

    print("[4/4] report", flush=True)
    seg_len = route.length_m / n_seg
    title = (f"{a.scenario}: {len(test)} test drives, route {route.length_m:.0f} m "
             f"({'true' if true_route else 'from GNSS'}), {n_seg} segments of "
             f"{seg_len:.0f} m (a perfect segmentor: mean {seg_len / 4:.0f} m, max {seg_len / 2:.0f} m); "
             f"segmentor {a.segmentor}; labels from {'truth (oracle)' if labels == 'truth' else 'GNSS'}"
             + (f"; IMU {degraded}" if degraded else ""))
    table = format_summary(summary, title)
    print(table)
    cal_line = (f"segmentor probabilities on the {cal['n_windows']} test windows: ECE {cal['ece']:.3f} "
                f"(mean confidence {cal['mean_confidence']:.2f}, accuracy {cal['accuracy']:.2f}, "
                f"mean log p(true) {cal['mean_log_p_true']:.2f})")
    if "within_2sd" in summary.get("fused", {}):
        cal_line += (f"; the fused estimate lies within its 2-sigma band {100 * summary['fused']['within_2sd']:.0f} % "
                     f"of the time (95 % if its uncertainty were calibrated)")
        if "within_q90" in summary["fused"]:
            cal_line += (f", between its 5 % and 95 % quantiles {100 * summary['fused']['within_q90']:.0f} % "
                         f"(90 % if calibrated)")
    if spc:
        cal_line += "\n\n" + format_front_end_speed(spc)
    extra["axle_echo"] = echo
    cal_line += "\n\n" + echo["sentence"]
    print(cal_line)
    plot_error_cdf(results, out / "error_cdf.png")
    if getattr(pos, "vibration_map_", None) is not None:
        plot_vibration_map(pos.vibration_map_, out / "vibration_map.png",
                           title=f"{a.scenario}: vibration map from {len(pos.vibration_map_.shifts_m)} training drives")
    for r in results[:3]:
        plot_drive(r, out / f"drive_{r.drive_id}.png", route_length_m=route.length_m)
    timings["total_s"] = time.perf_counter() - t_all
    machine = describe()
    report = {"command": " ".join(["python -m fusion.pipeline"] + (argv if argv is not None else sys.argv[1:])),
              "machine": machine, "scenario": a.scenario, "segmentor": a.segmentor, "n_segments": n_seg,
              "labels": labels, "resample_hz": a.resample_hz, "lowpass_hz": a.lowpass_hz,
              "route_length_m": route.length_m, "true_route_length_m": camp.route.length_m,
              "campaign": str(camp.root), "summary": summary, "timings": timings, **extra,
              "per_drive": {r.drive_id: {k: float(np.mean(v)) for k, v in r.errors.items()} for r in results}}
    (out / "report.json").write_text(json.dumps(report, indent=1), encoding="utf-8")
    (out / "report.md").write_text(
        f"# {a.scenario} with the {a.segmentor} segmentor\n\n```\n{table}\n```\n\n{cal_line}\n\n"
        f"Command: `{report['command']}`  \nMachine: {machine['cpu']}, {machine['cores']} cores  \n"
        f"Timings: " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()) + "\n\n"
        "![error CDF](error_cdf.png)\n", encoding="utf-8")
    print(f"wrote {out}/report.md, report.json, error_cdf.png and per-drive plots "
          f"({timings['total_s']:.0f} s in all)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
