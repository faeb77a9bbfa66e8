"""Training many routes at once: one positioner per route, on the engine of :mod:`fusion.parallel`.

A fleet operator has hundreds of routes. :func:`fit_routes` takes one :class:`RouteJob` per
route (its name, the paths of its training and validation exports, and its route file or
None to build it from their GNSS) and trains them in this process, in joblib's worker
processes or on a dask.distributed cluster. Each worker reads its own exports (so on a
remote cluster the paths must be visible to the workers), trains, tunes when it has
validation drives, and sends the trained positioner back; this process saves each one into
``out_dir / name`` (so the cluster needs no shared file system to write to). A route whose
training fails is reported with its error and the others are kept.
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

__all__ = ["RouteJob", "fit_routes"]


class RouteJob(NamedTuple):
    """One route to train."""

    name: str                       #: the model's folder name under ``out_dir``
    train: tuple                    #: paths of the training exports (with GNSS)
    validation: tuple = ()          #: paths of held-out exports to tune on
    route_file: str | None = None   #: the route (CSV or GeoJSON); None: from the training GNSS
    n_segments: int | None = None   #: None: one per 100 m, at most 40


def _fit_one(shared, job: RouteJob):
    """Worker: (name, trained positioner, None) or (name, None, error text)."""
    from .io.phyphox import read_phyphox
    from .pipeline import make_segmentor
    from .positioner import RoutePositioner, default_n_segments
    from .route import Route

    segmentor, seed = shared
    try:
        recs = [read_phyphox(p) for p in job.train]
        route = Route.from_file(job.route_file) if job.route_file else Route.from_gnss(recs, name=job.name)
        n_seg = job.n_segments or default_n_segments(route.length_m)
        seg = make_segmentor(segmentor, epochs=None, seed=seed, quick=False)
        if hasattr(seg, "n_jobs"):
            seg.n_jobs = 1            # one core per route: the routes are the parallel work
        pos = RoutePositioner(route, seg, n_segments=n_seg)
        pos.fit(recs)
        if job.validation:
            pos.tune([read_phyphox(p) for p in job.validation])
        return job.name, pos, None
    except Exception as exc:          # noqa: BLE001 - reported per route, the others go on
        return job.name, None, f"{type(exc).__name__}: {exc}"


def fit_routes(jobs, out_dir, *, segmentor: str = "forest", seed: int = 0, n_jobs: int = 1,
               scheduler: str | None = None, overwrite: bool = False, progress: bool = False) -> dict:
    """Train and save one positioner per :class:`RouteJob`.

    Returns ``{name: model folder}`` for the routes trained and ``{name: error}`` under the
    key ``"failures"`` for those that were not. Names must be distinct; an existing model
    folder is refused unless ``overwrite``.
    """
    jobs = [j if isinstance(j, RouteJob) else RouteJob(*j) for j in jobs]
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        raise ValueError(f"route names must be distinct (got {names})")
    for j in jobs:
        if not j.name or Path(j.name).name != j.name:
            raise ValueError(f"route name {j.name!r} must be a plain folder name")
        if not j.train:
            raise ValueError(f"route {j.name!r}: no training exports")
    out_dir = Path(out_dir)
    if not overwrite:
        taken = [n for n in names if (out_dir / n / "positioner.json").exists()]
        if taken:
            raise FileExistsError(f"{out_dir}: models already exist for {taken}; pass overwrite=True")
    from .parallel import parallel_map

    done: dict = {}
    failures: dict = {}

    def save(i, result):
        name, pos, err = result
        if pos is None:
            failures[name] = err
        else:
            done[name] = pos.save(out_dir / name, overwrite=overwrite)

    parallel_map(_fit_one, jobs, shared=(segmentor, seed), n_jobs=n_jobs, scheduler=scheduler,
                 progress=progress, desc="training routes", consume=save)
    return {**{n: done[n] for n in names if n in done}, "failures": failures}
