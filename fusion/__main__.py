"""``python -m fusion``: train a positioner on your recordings of a route, and locate new drives.

    python -m fusion train --out MODEL [--route ROUTE] [--segments 40] [--segmentor forest|cnn]
                           [--validation REC...] REC...
    python -m fusion locate --model MODEL [--out DIR] REC...

RECs are phyphox exports (a zip, its unpacked folder, or a ``Raw Data.csv``). For training,
each needs its GNSS track (``Location.csv``): it gives the labels, and without ``--route``
the route itself. Locating uses the accelerometer and gyroscope only; when a recording has
GNSS, its error against it is printed as a check.

Nothing is written next to the recordings. Existing outputs are never overwritten unless
``--force`` is given. A recording that cannot be read is reported by name and the others
go on; the exit status is then 1.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

__all__ = ["main"]


def _read_all(paths, *, progress: bool):
    """(recordings, failures): every path that reads, and 'path: problem' for the others."""
    from tqdm.auto import tqdm

    from .io.phyphox import read_phyphox

    recs, bad = [], []
    for p in tqdm(paths, desc="reading", disable=not progress):
        try:
            recs.append(read_phyphox(p))
        except (ValueError, OSError) as exc:
            bad.append(f"{p}: {exc}" if str(p) not in str(exc) else str(exc))
    return recs, bad


def _train(a) -> int:
    from segmentors import CNNSegmentor, ForestSegmentor

    from .positioner import RoutePositioner
    from .route import Route

    out = Path(a.out)
    if (out / "positioner.json").exists() and not a.force:
        print(f"error: {out} already holds a model; pass --force to replace it", file=sys.stderr)
        return 2
    recs, bad = _read_all(a.recordings, progress=not a.quiet)
    for b in bad:
        print(f"skipped: {b}", file=sys.stderr)
    if not recs:
        print("error: no recording could be read", file=sys.stderr)
        return 2
    no_gnss = [r.source for r in recs if r.gnss is None or not np.any(r.gnss.valid())]
    if no_gnss:
        print("error: training needs the GNSS track of every recording (for the labels); none in: "
              + ", ".join(map(str, no_gnss)), file=sys.stderr)
        return 2
    route = Route.from_file(a.route) if a.route else Route.from_gnss(recs, name=a.name)
    if a.segmentor == "cnn":
        seg = CNNSegmentor(seed=a.seed, epochs=a.epochs or 200, early_stopping=True, patience=30,
                           progress=not a.quiet)
    else:
        seg = ForestSegmentor(n_jobs=-1, random_state=a.seed)
    n_seg = a.segments or max(2, min(40, int(route.length_m // 100)))
    pos = RoutePositioner(route, seg, n_segments=n_seg)
    print(f"route {route.name!r}: {route.length_m:.0f} m, {n_seg} segments of {route.length_m / n_seg:.0f} m; "
          f"training the {a.segmentor} on {len(recs)} recordings")
    pos.fit(recs, progress=not a.quiet)
    if a.validation:
        vrecs, vbad = _read_all(a.validation, progress=not a.quiet)
        for b in vbad:
            print(f"skipped: {b}", file=sys.stderr)
        bad += vbad
        if vrecs:
            table = pos.tune(vrecs, progress=not a.quiet)
            best = (pos.config.hmm.emission_power, pos.config.kf.speed_sd_floor)
            print(f"tuned on {len(vrecs)} held-out recordings: emission power {best[0]:g}, speed floor "
                  f"{best[1]:g} m/s (mean error {table[best]:.0f} m; untuned {table.get((1.0, 1.0), float('nan')):.0f} m)")
    pos.save(out)
    print(f"saved {out}")
    return 1 if bad else 0


def _locate(a) -> int:
    from tqdm.auto import tqdm

    from .io.phyphox import read_phyphox
    from .positioner import RoutePositioner
    from .report import plot_track

    pos = RoutePositioner.load(a.model)
    if a.anywhere:
        from dataclasses import replace

        pos.config = replace(pos.config, start="uniform")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    names = [_stem(p) for p in a.recordings]
    if len(set(names)) != len(names):
        names = [f"{i:03d}-{n}" for i, n in enumerate(names)]
    targets = [out / f"{n}.track.csv" for n in names]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not a.force:
        print("error: would overwrite " + ", ".join(existing) + "; pass --force or another --out",
              file=sys.stderr)
        return 2
    failures, summary = [], {}
    for p, name, target in tqdm(list(zip(a.recordings, names, targets)), desc="locating", disable=a.quiet):
        try:
            rec = read_phyphox(p)
            track = pos.locate(rec)
        except (ValueError, OSError) as exc:
            failures.append(f"{p}: {exc}" if str(p) not in str(exc) else str(exc))
            continue
        lat, lon = pos.route.at(track.s_m)
        cols = {"time_s": track.time_s, "s_m": track.s_m, "s_sd_m": track.s_sd_m, "speed_mps": track.speed_mps,
                "lat_deg": lat, "lon_deg": lon, "segment_hmm": track.segment_hmm,
                "segment_paper": track.segment_paper, "segment_raw": track.segment_raw}
        header = ",".join(cols)
        rows = np.column_stack([np.asarray(v, float) for v in cols.values()])
        np.savetxt(target, rows, delimiter=",", header=header, comments="", fmt="%.6f")
        info = {"windows": len(track), "track": str(target)}
        s_ref = None
        if rec.gnss is not None and np.sum(rec.gnss.valid()) >= 2:
            try:
                s_ref = pos.route.distance_along(rec, track.time_s)
                e = np.abs(track.s_m - s_ref)
                info.update(mean_abs_error_vs_gnss_m=float(e.mean()), median_abs_error_vs_gnss_m=float(np.median(e)))
            except ValueError:
                s_ref = None
        plot_track(track, pos.route, out / f"{name}.png", s_reference=s_ref, title=f"{name} on {pos.route.name}")
        summary[name] = info
    (out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    for name, info in summary.items():
        check = (f", vs its own GNSS: mean {info['mean_abs_error_vs_gnss_m']:.0f} m, median "
                 f"{info['median_abs_error_vs_gnss_m']:.0f} m") if "mean_abs_error_vs_gnss_m" in info else ""
        print(f"{name}: {info['windows']} windows -> {info['track']}{check}")
    for f in failures:
        print(f"failed: {f}", file=sys.stderr)
    return 1 if failures else 0


def _stem(p) -> str:
    p = Path(p)
    name = p.parent.name if p.name.lower() == "raw data.csv" else p.name
    return name[:-4] if name.lower().endswith(".zip") else name


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fusion", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train a positioner on recordings of one route (with GNSS)")
    t.add_argument("recordings", nargs="+")
    t.add_argument("--out", required=True, help="folder for the model")
    t.add_argument("--validation", nargs="+", default=[], metavar="REC",
                   help="held-out recordings (with GNSS) to tune the HMM's emission power on")
    t.add_argument("--route", help="route file (CSV of lat,lon or GeoJSON); default: from the GNSS tracks")
    t.add_argument("--name", default="route", help="route name (without --route)")
    t.add_argument("--segments", type=int, default=None, help="default: one per 100 m, at most 40")
    t.add_argument("--segmentor", choices=["forest", "cnn"], default="forest")
    t.add_argument("--epochs", type=int, default=None, help="CNN epochs (default 200)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--force", action="store_true", help="replace a model already in --out")
    t.add_argument("--quiet", action="store_true", help="no progress bars")
    lo = sub.add_parser("locate", help="locate drives with a trained positioner (IMU only)")
    lo.add_argument("recordings", nargs="+")
    lo.add_argument("--model", required=True)
    lo.add_argument("--out", default="located", help="folder for the tracks and plots (default ./located)")
    lo.add_argument("--anywhere", action="store_true",
                    help="the drives may start anywhere on the route (default: at its start)")
    lo.add_argument("--force", action="store_true", help="overwrite tracks already in --out")
    lo.add_argument("--quiet", action="store_true", help="no progress bars")
    a = ap.parse_args(argv)
    try:
        return _train(a) if a.command == "train" else _locate(a)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
