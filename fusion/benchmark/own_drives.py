"""Benchmark on the user's own drives: a folder of phyphox exports of one route, with GNSS.

``python -m fusion.benchmark positioning --data DIR [--route FILE]`` reads nothing but the
exports. Each drive is located by a model trained on the other drives (leave-one-drive-out;
with more than ``max_folds`` drives, that many folds by drive), with the route built from
those drives' GNSS (or ``--route``) and their labels from it; when three or more drives
train a fold, the last of them is held out of training to tune on. Every estimator of the
simulated benchmark is compared (the dead reckonings, the constant speed and the speed
profile, the segmentor, L, the HMM, ours batch, smoothed and online), with the same table,
error CDF and per-drive plots. The reference is each drive's own GNSS (smoothed, along the
fold's route: :meth:`fusion.Route.distance_along`), so the errors include the GNSS's: the
report gives the phones' reported accuracy beside them.
"""
from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import numpy as np

from ..evaluate import evaluate_drives, summarise
from ..io.phyphox import PhyphoxWarning, find_exports, read_phyphox
from ..positioner import RoutePositioner, default_n_segments
from ..report import format_summary, plot_drive, plot_error_cdf
from ..route import Route
from .machine import describe

__all__ = ["read_folder", "gnss_reference", "run"]


class _GnssTruth:
    """A drive's GNSS as the reference, in the shape the evaluation takes."""

    def __init__(self, time_s, s_m):
        self.time_s, self.s_m = time_s, s_m


def read_folder(root) -> tuple[list, list]:
    """Every export under ``root`` (a folder of zips or export folders): (recordings, problems)."""
    check_paths(root)
    root = Path(root)
    recs, bad = [], []
    for p in sorted(root.iterdir()):
        if not (p.is_dir() or p.suffix.lower() == ".zip"):
            continue
        try:
            exports = find_exports(p)
        except (ValueError, OSError) as exc:
            bad.append(f"{p}: {exc}")
            continue
        for e in exports or [""]:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", PhyphoxWarning)
                    r = read_phyphox(p, export=e if len(exports) > 1 else None)
            except (ValueError, OSError) as exc:
                bad.append(str(exc))
                continue
            if r.gnss is None or not np.any(r.gnss.valid()):
                bad.append(f"{r.source}: no GNSS, so neither labels nor a reference")
                continue
            recs.append(r)
    return recs, bad


def gnss_reference(route: Route, rec) -> _GnssTruth:
    g = rec.gnss
    t = g.time_s[g.valid()]
    return _GnssTruth(t, route.distance_along(rec, t))


def _folds(n: int, max_folds: int) -> list[np.ndarray]:
    k = min(n, max_folds)
    return [np.arange(n)[i::k] for i in range(k)]


def check_paths(root, out_dir=None) -> None:
    """Refuse a folder of exports that is not one, and a report folder inside it (the
    reports go beside the exports, never among them: ``--out drives.json`` with the exports
    in ``drives/`` once made its report folder the data folder): ``FileNotFoundError``, ``ValueError``."""
    r = Path(root)
    if not r.is_dir():
        raise FileNotFoundError(f"{root}: no such folder of phyphox exports")
    if out_dir is not None:
        o, rr = Path(out_dir).resolve(), r.resolve()
        if o == rr or rr in o.parents:
            raise ValueError(f"{out_dir}: the report folder would lie inside the folder of exports {root}; "
                             "choose another --out (the exports are only read)")


def run(root, *, route_file=None, segmentor: str = "forest", n_segments: int | None = None,
        max_folds: int = 10, seed: int = 0, out_dir=None, progress: bool = True, command: str | None = None) -> dict:
    from ..pipeline import make_segmentor

    t_all = time.perf_counter()
    check_paths(root, out_dir)
    recs, bad = read_folder(root)
    if len(recs) < 2:
        raise ValueError(f"{root}: {len(recs)} readable drives with GNSS; leave-one-drive-out needs at least 2"
                         + (f" (problems: {'; '.join(bad)})" if bad else ""))
    # one route for the number of segments; each fold's own from its training drives (the
    # drive located must not shape the route it is measured along)
    given = Route.from_file(route_file) if route_file else None
    route = given or Route.from_gnss(recs, name=Path(root).name)
    n_seg = n_segments or default_n_segments(route.length_m)
    acc = np.concatenate([r.gnss.h_accuracy_m[np.isfinite(r.gnss.h_accuracy_m)] for r in recs])
    results, folds = [], []
    for k, test_idx in enumerate(_folds(len(recs), max_folds)):
        train_idx = [i for i in range(len(recs)) if i not in set(test_idx)]
        tune_idx = train_idx[-1:] if len(train_idx) >= 3 else []
        fit_idx = [i for i in train_idx if i not in tune_idx]
        fold_route = given or Route.from_gnss([recs[i] for i in train_idx], name=Path(root).name)
        pos = RoutePositioner(fold_route, make_segmentor(segmentor, epochs=None, seed=seed, quick=False),
                              n_segments=n_seg)
        pos.fit([recs[i] for i in fit_idx], progress=False)
        if tune_idx:
            pos.tune([recs[i] for i in tune_idx])
        drives = [(Path(str(recs[i].source)).name, recs[i], gnss_reference(fold_route, recs[i])) for i in test_idx]
        results += evaluate_drives(pos, drives, progress=progress)
        folds.append({"test": [d[0] for d in drives], "train": [Path(str(recs[i].source)).name for i in fit_idx],
                      "route_length_m": fold_route.length_m,
                      "tune": [Path(str(recs[i].source)).name for i in tune_idx],
                      "emission_power": pos.config.hmm.emission_power,
                      "speed_sd_floor": pos.config.joint.speed_sd_floor})
    summary = summarise(results)
    title = (f"{Path(root).name}: {len(recs)} drives, leave-one-drive-out ({len(folds)} folds), route "
             f"{route.length_m:.0f} m ({'--route' if route_file else 'from the GNSS of each fold’s training drives'}), "
             f"{n_seg} segments of "
             f"{route.length_m / n_seg:.0f} m; reference: each drive's own GNSS (reported accuracy median "
             f"{np.median(acc):.1f} m, p95 {np.percentile(acc, 95):.1f} m)")
    res = {"title": title, "command": command, "summary": summary, "folds": folds, "problems": bad, "machine": describe(),
           "n_segments": n_seg, "route_length_m": route.length_m, "seconds": time.perf_counter() - t_all,
           "gnss_accuracy_median_m": float(np.median(acc)),
           "per_drive": {r.drive_id: {k: float(np.mean(v)) for k, v in r.errors.items()} for r in results}}
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.json").write_text(json.dumps(res, indent=1), encoding="utf-8")
        (out / "report.md").write_text(f"```\n{format_summary(summary, title)}\n```\n\n![error CDF](error_cdf.png)\n",
                                       encoding="utf-8")
        plot_error_cdf(results, out / "error_cdf.png")
        for r in results[:3]:
            plot_drive(r, out / f"drive_{r.drive_id}.png", route_length_m=route.length_m)
    return res
