"""Parallel maps on an existing engine: joblib's processes on this machine, or a
dask.distributed cluster.

A fleet has hundreds of routes and thousands of drives; the library's own loops (simulating
a campaign, locating the test drives of a benchmark, locating a folder of recordings,
training many routes: :mod:`fusion.fleet`) hand their independent items to
:func:`parallel_map`, which runs them

- in order in this process (``n_jobs=1``, the default);
- in ``n_jobs`` worker processes of joblib's loky backend (``-1``: one per CPU);
- on a dask.distributed cluster (``scheduler``): the address of a running scheduler
  (``tcp://host:8786``), or ``'local'`` / ``'local:N'`` for a :class:`distributed.LocalCluster`
  of N single-threaded worker processes started for the call.

Every item's result comes back to the caller, in the items' order, whatever the engine: the
work is a pure function of its item (each simulated drive has its own seed), so the results
do not depend on where it ran, and files are written by the caller, so that a cluster needs
no shared file system. dask is an optional dependency (``pip install 'vibroloc[cluster]'``).
"""
from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterable

__all__ = ["parallel_map", "dask_client", "check_scheduler"]


def check_scheduler(scheduler: str | None) -> str | None:
    """``scheduler`` checked: None, ``'local'``, ``'local:N'`` (N >= 1) or an address."""
    if scheduler is None:
        return None
    s = str(scheduler).strip()
    if s == "local" or s.startswith("local:"):
        n = s.partition(":")[2] or "2"
        if not n.isdigit() or int(n) < 1:
            raise ValueError(f"scheduler {scheduler!r}: 'local:N' needs a worker count N >= 1")
        return f"local:{int(n)}"
    if not s or any(c.isspace() for c in s):
        raise ValueError(f"scheduler {scheduler!r} is not an address (tcp://host:port) or 'local:N'")
    return s


@contextmanager
def dask_client(scheduler: str):
    """A ``distributed.Client`` for ``scheduler`` (see :func:`check_scheduler`), closed on exit
    (with the LocalCluster it started, if any)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ImportError("a dask scheduler needs dask.distributed: pip install 'vibroloc[cluster]'") from None
    s = check_scheduler(scheduler)
    if s.startswith("local:"):
        with LocalCluster(n_workers=int(s.partition(":")[2]), threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            yield client
    else:
        with Client(s) as client:
            yield client


def parallel_map(fn: Callable, items: Iterable, *, shared=None, n_jobs: int | None = 1,
                 scheduler: str | None = None, progress: bool = False, desc: str | None = None,
                 consume: Callable | None = None) -> list:
    """``[fn(shared, x) for x in items]`` (or ``fn(x)`` when ``shared`` is None), on the engine
    the arguments choose (see the module docstring).

    ``fn`` must be a module-level function (it is pickled to the workers). ``shared`` is sent
    once per worker on a dask cluster (scattered), once per item to joblib's processes.
    ``consume(i, result)``, when given, gets each result as it arrives (in any order on a
    cluster) and the result is not kept: the list returned then holds None.
    """
    from tqdm.auto import tqdm

    items = list(items)
    args = (lambda x: (x,)) if shared is None else (lambda x: (shared, x))
    out = [None] * len(items)

    def take(i, r):
        if consume is None:
            out[i] = r
        else:
            consume(i, r)
        bar.update()

    bar = tqdm(total=len(items), desc=desc, disable=not progress)
    try:
        if scheduler is not None:
            _on_dask(fn, items, shared, scheduler, take)
        elif (n_jobs if n_jobs is not None else 1) == 1 or len(items) <= 1:
            for i, x in enumerate(items):
                take(i, fn(*args(x)))
        else:
            from joblib import Parallel, delayed

            results = Parallel(n_jobs=n_jobs, return_as="generator")(delayed(fn)(*args(x)) for x in items)
            for i, r in enumerate(results):
                take(i, r)
        return out
    finally:
        bar.close()


def _on_dask(fn, items, shared, scheduler, take) -> None:
    from distributed import as_completed

    with dask_client(scheduler) as client:
        if shared is None:
            futures = client.map(fn, items, pure=False)
        else:
            sh = client.scatter(shared, broadcast=True)
            futures = client.map(fn, [sh] * len(items), items, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for f in as_completed(futures):
            take(index[f.key], f.result())     # a failed item raises its own exception here
            f.release()
