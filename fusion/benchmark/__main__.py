"""``python -m fusion.benchmark``: speed and accuracy, measured and written down."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .machine import describe


def _campaign_args(p, scenario: str = "car", *, seed: bool = True) -> None:
    """The simulated campaign a command runs on: ``--scenario``, ``--seed``, ``--cache``."""
    p.add_argument("--scenario", default=scenario)
    if seed:
        p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache", default=".cache/sim")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fusion.benchmark", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("strapdown", help="speed of P and of the mechanization (1 h at 200 Hz)")
    p.add_argument("--duration-s", type=float, default=3600.0)
    p = sub.add_parser("realism", help="simulated vs real phyphox car recordings, and difficulty")
    _campaign_args(p, "car")
    p.add_argument("--plot-dir", default="runs/realism")
    p = sub.add_parser("gnss-labels", help="routes and training labels from GNSS against the simulator's truth")
    _campaign_args(p, "car")
    p = sub.add_parser("hostile", help="seeded mutations of a phyphox export through the reader, by outcome")
    p.add_argument("--cases", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--real", type=Path, default=None, help="a real export folder to mutate (default: simulated)")
    p = sub.add_parser("sweep", help="error against the number of segments N and the window length")
    _campaign_args(p, "car-quick")
    p.add_argument("--truth-labels", action="store_true")
    p.add_argument("--plot", type=Path, default=Path("runs/sweep.png"))
    p = sub.add_parser("delay", help="error against the delay of fixed-lag smoothing (K = 0, 1, 2, 5, 10)")
    _campaign_args(p, "car-quick")
    p = sub.add_parser("recovery", help="detours off the route, a 60 s gap, wrong windows: on-route chance, recovery")
    _campaign_args(p, "car-quick")
    p.add_argument("--model", type=Path, default=None, help="a saved model of the scenario (default: train one)")
    p.add_argument("--detours", type=int, default=6)
    p = sub.add_parser("filter-speed", help="the joint filter's step, the road-profile update and locate, one core")
    p.add_argument("--model", type=Path, default=Path("runs/car-forest/model"),
                   help="a saved model for the end-to-end locate timing (skipped when absent)")
    _campaign_args(p, "car", seed=False)
    p = sub.add_parser("envelope", help="how alike two simulated drives' vibration envelopes are, by GNSS and truth")
    _campaign_args(p, "car")
    p.add_argument("--drives", type=int, default=10, help="drives, two from each vehicle in turn")
    p = sub.add_parser("gravity-drift", help="how far P's gravity estimate strays from the stops' gravity (simulated)")
    _campaign_args(p, "car-quick")
    p.add_argument("--drives", type=int, default=None, help="only the first N drives")
    p = sub.add_parser("one-drive", help="a model trained on one drive, untuned (as the real pair is run)")
    _campaign_args(p, "car-one")
    p.add_argument("--segments", type=int, default=20)
    p.add_argument("--drives", default="0,1,5", help="training-split indices of the drives to train on, in turn")
    p = sub.add_parser("report", help="regenerate docs/RESULTS.md from the runs' JSON")
    p.add_argument("--to", type=Path, default=Path("docs/RESULTS.md"))
    p = sub.add_parser("segmentors", help="CNN and forest speed (inference, features, training per epoch)")
    _campaign_args(p, "car")
    p.add_argument("--device", default="auto")
    p.add_argument("--max-drives", type=int, default=None, help="use only the first N training drives")
    p = sub.add_parser("real-dr", help="dead reckoning on real phyphox recordings against their own GNSS")
    p.add_argument("--root", type=Path, default=None,
                   help="folder of phyphox recordings (default: shared/data/phyphox-car-gyor)")
    p = sub.add_parser("positioning", help="all estimators on a scenario's test drives (runs the pipeline)")
    p.add_argument("--scenario", default="car")
    p.add_argument("--segmentor", default="forest", choices=["forest", "cnn"])
    p.add_argument("--epochs", type=int, default=None)
    p.add_argument("--unseen-vehicles", type=int, default=0, metavar="K",
                   help="test on every drive of the last K vehicles, train on the others")
    p.add_argument("--no-tune", action="store_true", help="keep the filters' defaults")
    p.add_argument("--truth-labels", action="store_true", help="oracle: the simulator's true route and labels")
    p.add_argument("--data", type=Path, default=None,
                   help="a folder of your own phyphox exports of one route (with GNSS): leave-one-drive-out")
    p.add_argument("--route", type=Path, default=None, help="with --data: the route file (default: from GNSS)")
    p.add_argument("--segments", type=int, default=None, help="with --data: number of segments")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="simulate and locate on a dask.distributed cluster (an address, or 'local:N'); "
                        "not with --data")
    for sp in sub.choices.values():
        sp.add_argument("--out", type=Path, help="write the results as JSON here")
    args = ap.parse_args(argv)
    machine = describe()
    print(f"machine: {machine['cpu']}, {machine['cores']} cores, Python {machine['python']}")
    if args.command == "strapdown":
        from . import strapdown_speed

        res = strapdown_speed.run(duration_s=args.duration_s)
        print(strapdown_speed.format_table(res))
    elif args.command == "realism":
        from ..sim import make_campaign
        from . import realism_report

        camp = make_campaign(args.scenario, args.cache, seed=args.seed, n_jobs=-1)
        res = realism_report.run(camp, out_dir=Path(args.plot_dir))
        res["difficulty"] = realism_report.difficulty(camp)
        print(realism_report.format_table(res))
        print(f"PSD plot: {args.plot_dir}/realism_psd.png")
        d = res["difficulty"]
        print(f"difficulty: random forest on window mean/std, 40 segments, unseen cars {d['test_cars']}: "
              f"raw accuracy {d['acc_unseen_cars']:.3f} ({d['n_test']} windows)")
    elif args.command == "gnss-labels":
        from ..sim import make_campaign
        from . import gnss_labels
        from .realism_report import REAL

        camp = make_campaign(args.scenario, args.cache, seed=args.seed, n_jobs=-1)
        res = gnss_labels.run(camp, real_dir=REAL)
        print(gnss_labels.format_table(res))
    elif args.command == "hostile":
        from . import hostile

        res = hostile.run(args.cases, seed=args.seed, real=args.real)
        print(hostile.format_table(res))
    elif args.command == "sweep":
        from . import sweep

        res = sweep.run(args.scenario, cache=args.cache, seed=args.seed, truth_labels=args.truth_labels)
        print(sweep.format_table(res))
        print(f"plot: {sweep.plot(res, args.plot)}")
    elif args.command == "delay":
        from . import delay

        res = delay.run(args.scenario, cache=args.cache, seed=args.seed)
        print(delay.format_table(res))
    elif args.command == "recovery":
        from . import recovery

        res = recovery.run(args.scenario, model=args.model, cache=args.cache, seed=args.seed, n_detours=args.detours)
        print(recovery.format_table(res))
    elif args.command == "filter-speed":
        from . import filter_speed

        rec = None
        if (args.model / "positioner.json").is_file():
            from ..sim.campaign import make_campaign

            camp = make_campaign(args.scenario, args.cache, progress=False)
            rec = camp.recording(camp.split("test")[0])
        res = filter_speed.run(model_dir=args.model if rec is not None else None, recording=rec)
        print(filter_speed.format_table(res))
    elif args.command == "envelope":
        from . import envelope_realism

        res = envelope_realism.run(args.scenario, cache=args.cache, seed=args.seed, n_drives=args.drives)
        print(envelope_realism.format_table(res))
    elif args.command == "gravity-drift":
        from . import gravity_drift

        res = gravity_drift.run(args.scenario, cache=args.cache, seed=args.seed, n_drives=args.drives)
        print(gravity_drift.format_table(res))
    elif args.command == "one-drive":
        from . import one_drive

        try:
            drives = [int(x) for x in args.drives.split(",")]
        except ValueError:
            ap.error(f"--drives must be comma-separated integers (got {args.drives!r})")
        if min(drives) < 0 or len(set(drives)) != len(drives):
            ap.error(f"--drives must be distinct indices >= 0 (got {args.drives!r})")
        if args.segments < 1:
            ap.error(f"--segments must be at least 1 (got {args.segments})")
        res = one_drive.run(args.scenario, n_segments=args.segments, drives=drives, cache=args.cache, seed=args.seed)
        print(one_drive.format_table(res))
    elif args.command == "report":
        from . import results_doc

        root = Path(__file__).resolve().parents[2]
        print(f"wrote {results_doc.main(root, root / args.to if not args.to.is_absolute() else args.to)}")
        return 0
    elif args.command == "segmentors":
        import numpy as np

        from ..positioner import RoutePositioner
        from ..sim import make_campaign
        from . import segmentor_speed

        camp = make_campaign(args.scenario, args.cache, seed=args.seed, n_jobs=-1)
        train = camp.split("train")[: args.max_drives]
        pos = RoutePositioner(camp.route, None, n_segments=40)
        X, y, _, _ = pos.dataset([camp.recording(d) for d in train], [camp.truth(d) for d in train])
        res = segmentor_speed.run(X.astype(np.float64), y, device=args.device)
        print(segmentor_speed.format_table(res))
    elif args.command == "real-dr":
        from . import real_dr
        from .realism_report import REAL

        res = real_dr.run(args.root or REAL)
        print(real_dr.format_table(res))
        var = real_dr.run_variants(args.root or REAL)
        print(real_dr.format_variants(var))
        res = {"native": res, "variants": var}
    elif args.command == "positioning" and args.data is not None:
        from ..report import format_summary
        from . import own_drives

        if args.scheduler:
            ap.error("--scheduler applies to the simulated scenarios; --data runs in one process")
        out = args.out.parent / args.out.stem if args.out else Path("runs") / f"own-{args.data.name}"
        try:
            own_drives.check_paths(args.data, out)
            if args.route is not None and not Path(args.route).is_file():
                raise ValueError(f"{args.route}: no such route file")
        except (ValueError, OSError) as e:      # a folder, a route file or an --out that will not do
            print(f"error: {e}", file=sys.stderr)
            return 2
        res = own_drives.run(args.data, route_file=args.route, segmentor=args.segmentor,
                             n_segments=args.segments, out_dir=out,
                             command=" ".join(["python -m fusion.benchmark"] + list(sys.argv[1:] if argv is None
                                                                                   else argv)))
        print(format_summary(res["summary"], res["title"]))
        for p_ in res["problems"]:
            print(f"skipped: {p_}")
        print(f"wrote {out}/report.md, report.json, error_cdf.png")
    elif args.command == "positioning":
        from .. import pipeline

        argv2 = ["--scenario", args.scenario, "--segmentor", args.segmentor,
                 "--out", f"runs/bench-{args.scenario}-{args.segmentor}"]
        if args.epochs:
            argv2 += ["--epochs", str(args.epochs)]
        if args.unseen_vehicles:
            argv2 += ["--unseen-vehicles", str(args.unseen_vehicles)]
            argv2[argv2.index("--out") + 1] += f"-unseen{args.unseen_vehicles}"
        if args.no_tune:
            argv2 += ["--no-tune"]
        if args.truth_labels:
            argv2 += ["--truth-labels"]
            argv2[argv2.index("--out") + 1] += "-truth"
        if args.scheduler:
            argv2 += ["--scheduler", args.scheduler]
        return pipeline.main(argv2)
    else:  # pragma: no cover - argparse refuses unknown commands
        return 2
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"machine": machine, "command": " ".join(["python -m fusion.benchmark"] + list(
                                            sys.argv[1:] if argv is None else argv)),
                                        "results": res}, indent=2, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
