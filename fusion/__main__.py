"""``python -m fusion``: train a positioner on your recordings of a route, and locate new drives.

    python -m fusion train --out MODEL [--route ROUTE] [--segments 40] [--segmentor forest|cnn]
                           [--validation REC...] REC...
    python -m fusion locate --model MODEL [--out DIR] REC...

RECs are phyphox exports (a zip, its unpacked folder, or a ``Raw Data.csv``). For training,
each needs its GNSS track (``Location.csv``): it gives the labels, and without ``--route``
the route itself. Locating uses the accelerometer and gyroscope only; when a recording has
GNSS, its error against it is printed as a check.

Nothing is written next to the recordings. Existing outputs are never overwritten unless
``--force`` is given; ``summary.json`` gathers the results of every ``locate`` into the same
folder. A recording that cannot be read or located is reported by name (in ``summary.json``
too, under ``failures``) and the others go on; the exit status is then 1. A folder or zip
holding several exports is located export by export. ``--debug`` shows tracebacks.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

__all__ = ["main"]


class _Failures:
    """Recordings that could not be used: named, with the problem, for the terminal and
    ``summary.json``."""

    def __init__(self, debug: bool):
        self.debug, self.items = debug, []

    def add(self, path, exc: BaseException) -> None:
        msg = str(exc) or type(exc).__name__
        if not isinstance(exc, (ValueError, OSError)):
            msg = f"{type(exc).__name__}: {msg}"      # not a documented error: say what it was
        self.items.append({"recording": str(path), "error": msg if str(path) in msg else f"{path}: {msg}"})
        if self.debug:
            import traceback

            traceback.print_exception(exc, file=sys.stderr)

    def __bool__(self) -> bool:
        return bool(self.items)


def _expand(paths) -> list[tuple[str, str, str | None]]:
    """(shown name, path, export) per recording: a folder or zip holding several phyphox
    exports gives one entry per export, each read on its own (never combined)."""
    from .io.phyphox import find_exports

    out = []
    for p in paths:
        try:
            exports = find_exports(p)
        except (ValueError, OSError):
            exports = [""]          # read_phyphox will name the problem
        if len(exports) > 1:
            out += [(f"{p}!{e}", str(p), e) for e in exports]
        else:
            out.append((str(p), str(p), None))
    return out


def _read_one(path, export):
    """read_phyphox, with its warnings shown on stderr (they name the file and line)."""
    import warnings

    from .io.phyphox import PhyphoxWarning, read_phyphox

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PhyphoxWarning)
        rec = read_phyphox(path, export=export)
    for w in caught:
        if issubclass(w.category, PhyphoxWarning):
            print(f"warning: {w.message}", file=sys.stderr)
    return rec


def _read_all(paths, failures: _Failures, *, progress: bool):
    """Every recording that reads; the others go to ``failures``."""
    from tqdm.auto import tqdm

    recs = []
    for shown, p, export in tqdm(_expand(paths), desc="reading", disable=not progress):
        try:
            recs.append(_read_one(p, export))
        except Exception as exc:  # noqa: BLE001 - a user's file: name it and go on
            failures.add(shown, exc)
    return recs


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 (got {v})")
    return v


def _check_out_dir(out: Path, what: str) -> None:
    """Before any long work: the output folder can be made and written."""
    import os

    if out.exists() and not out.is_dir():
        raise ValueError(f"{what} {out} exists and is not a folder")
    parent = out if out.exists() else next((q for q in out.parents if q.exists()), Path("."))
    if not os.access(parent, os.W_OK):
        raise ValueError(f"{what} {out}: {parent} is not writable")


def _check_out_not_in_recordings(out: Path, recordings) -> None:
    """The tracks are never written into a recording's folder (the user's files are not
    touched, and a CSV among an export's files is one more file for its reader to judge)."""
    from .io.phyphox import find_exports

    o = out.resolve()
    for r in recordings:
        rp = Path(r)
        if not rp.is_dir():
            continue
        try:
            exports = find_exports(rp)
        except Exception:  # noqa: BLE001 - the recording's own error is reported when it is read
            continue
        for e in exports:
            ep = (rp / e).resolve()
            if o == ep or ep in o.parents:
                raise ValueError(f"--out {out} lies in the recording {rp / e}: write the tracks elsewhere "
                                 "(nothing is written into a recording)")


def _train(a) -> int:
    from segmentors import CNNSegmentor, ForestSegmentor

    from .model_file import MODEL_FILES
    from .positioner import PositionerConfig, RoutePositioner, default_n_segments
    from .tuning import tuning_line
    from .route import Route

    out = Path(a.out)
    _check_out_dir(out, "--out")
    present = [f for f in MODEL_FILES if (out / f).exists()]
    if present and not a.force:
        print(f"error: {out} already holds a model ({', '.join(present)}); pass --force to replace it",
              file=sys.stderr)
        return 2
    failures = _Failures(a.debug)
    recs = _read_all(a.recordings, failures, progress=not a.quiet)
    vrecs = _read_all(a.validation, failures, progress=not a.quiet) if a.validation else []
    for f in failures.items:
        print(f"skipped: {f['error']}", file=sys.stderr)
    if not recs:
        print("error: no recording could be read", file=sys.stderr)
        return 2
    no_gnss = [r.source for r in recs + vrecs if r.gnss is None or not np.any(r.gnss.valid())]
    if no_gnss:
        print("error: training and tuning need the GNSS track of every recording (for the labels); none in: "
              + ", ".join(map(str, no_gnss)), file=sys.stderr)
        return 2
    route = Route.from_file(a.route) if a.route else Route.from_gnss(recs, name=a.name)
    if a.segmentor == "cnn":
        seg = CNNSegmentor(random_state=a.seed, epochs=a.epochs or 200, early_stopping=True, patience=30,
                           progress=not a.quiet)
    else:
        seg = ForestSegmentor(n_jobs=-1, random_state=a.seed)
    n_seg = a.segments or default_n_segments(route.length_m)
    pos = RoutePositioner(route, seg, n_segments=n_seg, config=PositionerConfig(axle_echo=a.axle_echo))
    print(f"route {route.name!r}: {route.length_m:.0f} m, {n_seg} segments of {route.length_m / n_seg:.0f} m; "
          f"training the {a.segmentor} on {len(recs)} recordings")
    pos.fit(recs, progress=not a.quiet)
    from .speed_scale import axle_echo_summary

    print(axle_echo_summary(pos)["sentence"])
    if vrecs:
        table = pos.tune(vrecs, progress=not a.quiet)
        print(f"tuned on {len(vrecs)} held-out recordings: {tuning_line(pos.tuning_)} (untuned "
              f"{table.get((1.0, 1.0), float('nan')):.0f} m)")
    pos.save(out, overwrite=a.force)
    print(f"saved {out}")
    return 1 if failures else 0


def _locate(a) -> int:
    from .parallel import check_scheduler, parallel_map
    from .positioner import RoutePositioner
    from .report import plot_track

    out = Path(a.out)
    _check_out_dir(out, "--out")
    _check_out_not_in_recordings(out, a.recordings)
    a.scheduler = check_scheduler(a.scheduler)
    pos = RoutePositioner.load(a.model)
    if a.anywhere:
        from dataclasses import replace

        pos.config = replace(pos.config, start="uniform")
    formats = {f.strip().lower() for f in a.format.split(",") if f.strip()}
    if not formats or formats - {"csv", "geojson"}:
        print(f"error: --format takes csv and/or geojson (got {a.format!r})", file=sys.stderr)
        return 2
    items = _expand(a.recordings)
    names = [_stem(p) + (f"-{e.strip('/').replace('/', '-')}" if e else "") for _, p, e in items]
    if len(set(names)) != len(names):
        names = [f"{i:03d}-{n}" for i, n in enumerate(names)]
    targets = [out / f"{n}.track.csv" for n in names]
    existing = [str(t) for t in targets if t.exists() and "csv" in formats]
    existing += [str(out / f"{n}.geojson") for n in names if (out / f"{n}.geojson").exists() and "geojson" in formats]
    existing += [str(out / f"{n}.png") for n in names if (out / f"{n}.png").exists()]
    if existing and not a.force:
        print("error: would overwrite " + ", ".join(existing) + "; pass --force or another --out",
              file=sys.stderr)
        return 2
    summary_path = out / "summary.json"
    previous = _read_summary(summary_path)
    if previous is None and summary_path.exists() and not a.force:
        print(f"error: {summary_path} exists but is not a summary written by this tool; pass --force to "
              f"replace it or choose another --out", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    failures, summary = _Failures(a.debug), {}
    merged = previous or {"recordings": {}, "failures": []}

    def write_summary(done_shown: set) -> None:
        # after every recording: an interruption keeps every result so far
        merged["recordings"].update(summary)
        new_fail = {x["recording"] for x in failures.items}
        merged["failures"] = [f for f in merged["failures"] if f["recording"] not in done_shown
                              and f["recording"] not in new_fail] + failures.items
        tmp = summary_path.with_name(summary_path.name + ".part")
        tmp.write_text(json.dumps(merged, indent=1), encoding="utf-8")
        tmp.replace(summary_path)

    done_shown, handled = set(), set()   # the recordings located; the items with a result

    def handle(i, result) -> None:
        handled.add(i)
        rec, track, exc = result
        shown, name, target = items[i][0], names[i], targets[i]
        try:
            if exc is not None:
                raise exc
            info = _write_track(pos, rec, track, target if "csv" in formats else None,
                                out / f"{name}.png", name, plot_track)
            if "geojson" in formats:
                info["geojson"] = str(track.to_geojson(pos.route, out / f"{name}.geojson", overwrite=True))
            info["model"] = str(a.model)
            summary[name] = info
            merged["recordings"].pop(name, None)
            done_shown.add(shown)
        except Exception as exc:  # noqa: BLE001 - a user's file: name it, go on with the others
            failures.add(shown, exc)
            merged["recordings"].pop(name, None)     # an earlier result of it is no longer current
        write_summary(done_shown)

    try:
        try:
            parallel_map(_locate_one, items, shared=pos, n_jobs=a.jobs, scheduler=a.scheduler,
                         progress=not a.quiet, desc="locating", consume=handle)
        except Exception as exc:  # noqa: BLE001 - the engine failed (a worker killed, the scheduler lost)
            # every recording not done yet is named, with the engine's error; the done ones stay
            for i, (shown, _, _) in enumerate(items):
                if i not in handled:
                    failures.add(shown, RuntimeError(f"{shown}: not located: the parallel engine failed "
                                                     f"({type(exc).__name__}: {exc})"))
                    merged["recordings"].pop(names[i], None)
    finally:
        write_summary(done_shown)
    for name, info in summary.items():
        if "mean_abs_error_vs_gnss_m" in info:
            check = (f", vs its own GNSS: mean {info['mean_abs_error_vs_gnss_m']:.0f} m, median "
                     f"{info['median_abs_error_vs_gnss_m']:.0f} m"
                     + ("" if info["gnss_checked_windows"] == info["windows"] else
                        f" (on the {info['gnss_checked_windows']} windows its fixes cover)"))
        else:
            check = f" ({info['gnss_check']})"
        print(f"{name}: {info['windows']} windows -> {info['track'] or info.get('geojson')}{check}")
    for f in failures.items:
        print(f"failed: {f['error']}", file=sys.stderr)
    return 1 if failures else 0


def _locate_one(pos, item):
    """Worker: read and locate one recording; its error is returned, not raised."""
    import warnings

    from .positioner import RateWarning

    _, p, export = item
    try:
        rec = _read_one(p, export)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RateWarning)
            track = pos.locate(rec)
        for w in caught:
            if issubclass(w.category, RateWarning):
                print(f"warning: {w.message}", file=sys.stderr)
            else:       # what catch_warnings took that is not ours goes on as it would have
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        return rec, track, None
    except Exception as exc:  # noqa: BLE001 - the caller names it with the file
        return None, None, exc


def _read_summary(path: Path) -> dict | None:
    """An earlier summary.json of this tool, or None (absent or not ours)."""
    if not path.is_file():
        return None
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, OSError):
        return None
    if not (isinstance(d, dict) and isinstance(d.get("recordings"), dict) and isinstance(d.get("failures"), list)
            and all(isinstance(f, dict) and isinstance(f.get("recording"), str) for f in d["failures"])):
        return None
    return d


def _write_track(pos, rec, track, target: Path, png: Path, name: str, plot_track) -> dict:
    lat, lon = pos.route.at(track.s_m)
    cols = {"time_s": track.time_s, "s_m": track.s_m, "s_mean_m": track.s_mean_m, "s_sd_m": track.s_sd_m, "s_q05_m": track.s_q05_m,
            "s_q95_m": track.s_q95_m, "speed_mps": track.speed_mps, "on_route_prob": track.on_route_prob,
            "lat_deg": lat, "lon_deg": lon, "segment_hmm": track.segment_hmm,
            "segment_paper": track.segment_paper, "segment_raw": track.segment_raw}
    rows = np.column_stack([np.asarray(v, float) for v in cols.values()])
    if target is not None:
        tmp = target.with_name(target.name + ".part")
        np.savetxt(tmp, rows, delimiter=",", header=",".join(cols), comments="", fmt="%.6f")
        tmp.replace(target)
    info = {"windows": len(track), "track": str(target) if target is not None else None, "source": rec.source}
    s_ref = None
    if rec.gnss is not None and np.sum(rec.gnss.valid()) >= 2:
        try:
            s_ref = pos.route.distance_along(rec, track.time_s)
        except ValueError as exc:
            s_ref = None
            info["gnss_check"] = f"its GNSS could not be used as a check ({exc})"
        if s_ref is not None:
            # only where fixes are: distance_along holds its first or last value beyond them,
            # and a GNSS that stops after a minute would be compared with the rest of the drive
            covered = _near_fixes(rec.gnss, track.time_s)
            s_ref = np.where(covered, s_ref, np.nan)
            if not covered.any():
                info["gnss_check"] = "its GNSS does not cover any window: not checked"
            else:
                e = np.abs(track.s_m - s_ref)[covered]
                info.update(mean_abs_error_vs_gnss_m=float(e.mean()), median_abs_error_vs_gnss_m=float(np.median(e)),
                            gnss_checked_windows=int(covered.sum()),
                            gnss_check="checked against its own GNSS" + (
                                "" if covered.all() else f" on the {int(covered.sum())} of {covered.size} "
                                                         "windows its fixes cover"))
    else:
        info["gnss_check"] = ("no GNSS in the recording: it was not checked against the route, so a drive "
                              "on another road would not be noticed")
    plot_track(track, pos.route, png, s_reference=s_ref, title=f"{name} on {pos.route.name}")
    return info


#: a window is checked against the GNSS only within this many seconds of a usable fix
CHECK_NEAR_FIX_S = 15.0


def _near_fixes(gnss, time_s, max_accuracy_m: float = 50.0) -> np.ndarray:
    """Which of ``time_s`` lie within :data:`CHECK_NEAR_FIX_S` of a usable fix (finite,
    accuracy no worse than ``max_accuracy_m``, as :meth:`fusion.route.Route.distance_along`)."""
    from .gnss import time_to_nearest_fix

    ok = gnss.valid() & ~(gnss.h_accuracy_m > max_accuracy_m)
    return time_to_nearest_fix(gnss.time_s[ok], time_s) <= CHECK_NEAR_FIX_S


def _stem(p) -> str:
    p = Path(p)
    if not p.name or p.name in (".", ".."):
        p = p.resolve()          # ('locate .' had named its tracks '.track.csv')
    name = p.parent.name if p.name.lower() == "raw data.csv" else p.name
    return name[:-4] if name.lower().endswith(".zip") else name


def main(argv=None) -> int:
    ap = build_parser()
    a = ap.parse_args(argv)
    return _run(ap, a)


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser (``train``, ``locate``, ...)."""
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
    t.add_argument("--segments", type=_positive_int, default=None, help="default: one per 100 m, at most 40")
    t.add_argument("--segmentor", choices=["forest", "cnn"], default="forest")
    t.add_argument("--epochs", type=_positive_int, default=None, help="CNN epochs (default 200)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--axle-echo", choices=["auto", "on", "off"], default="auto", metavar="{auto,on,off}",
                   help="the dead reckoning also reads the axle echo (speed from the wheelbase delay between the "
                        "front and rear wheels' bumps; its wheelbase learned from these recordings' GNSS speed): "
                        "'auto' (the default) where the recordings agree on one wheelbase (one vehicle), 'on' "
                        "with their mean whatever their spread, 'off' never")
    t.add_argument("--force", action="store_true", help="replace a model already in --out")
    t.add_argument("--quiet", action="store_true", help="no progress bars")
    t.add_argument("--debug", action="store_true", help="show the traceback of each failure")
    lo = sub.add_parser("locate", help="locate drives with a trained positioner (IMU only)")
    lo.add_argument("recordings", nargs="+")
    lo.add_argument("--model", required=True)
    lo.add_argument("--out", default="located", help="folder for the tracks and plots (default ./located)")
    lo.add_argument("--anywhere", action="store_true",
                    help="the drives may start anywhere on the route (default: at its start)")
    lo.add_argument("--format", default="csv", help="track formats, comma-separated: csv, geojson (default csv; "
                                                    "a PNG plot is always written)")
    lo.add_argument("--force", action="store_true", help="overwrite tracks already in --out")
    lo.add_argument("--quiet", action="store_true", help="no progress bars")
    lo.add_argument("--jobs", type=int, default=1, help="recordings located in parallel processes (-1: one per CPU)")
    lo.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="locate on a dask.distributed cluster: its scheduler's address, or 'local:N'")
    lo.add_argument("--debug", action="store_true", help="show the traceback of each failure")
    return ap


def _run(ap, a) -> int:
    try:
        return _train(a) if a.command == "train" else _locate(a)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - no traceback reaches the user without --debug
        if a.debug:
            raise
        kind = "" if isinstance(exc, (ValueError, OSError)) else f"{type(exc).__name__}: "
        print(f"error: {kind}{exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
