"""One way to map a function over independent jobs: in this process, on local worker
processes, or on a Dask cluster - with the results in the order of the jobs whichever
ran them, so a campaign gives the same answer on one worker, on many, or on Dask.

Used by ``rigloop dataset`` (``rigloop.classifier.dataset``) and ``rigloop hil
campaign`` (``rigloop_hil.campaign``).  The function and its arguments must be
picklable (a module-level function and plain data); each job's result must depend on
its argument only.

``workers``: 1 runs the jobs here, one after the other; N > 1 (or None: the CPU count)
on a ``ProcessPoolExecutor`` of that many processes.  ``scheduler``: the address of a
running Dask scheduler (``tcp://HOST:PORT``), or ``"local"`` for a Dask
``LocalCluster`` of ``workers`` (default: the CPU count) single-threaded worker
processes started for the call and closed after it.  Errors reaching Dask raise
:class:`SchedulerError` with what to do.

No rigloop imports here: this module is the bottom of the building.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import as_completed as _done
from typing import Any


class SchedulerError(Exception):
    """Dask is missing or its scheduler cannot be reached; the message says what to do."""


def where(workers: int | None = None, scheduler: str | None = None) -> str:
    """What :func:`map_ordered` with these arguments runs on, in words (for reports):
    ``"dask tcp://..."``, ``"dask LocalCluster (N workers)"``, ``"N local workers"``."""
    if scheduler == "local":
        return f"dask LocalCluster ({workers or os.cpu_count() or 1} workers)"
    if scheduler:
        return f"dask {scheduler}"
    return f"{workers or os.cpu_count() or 1} local workers"


def map_ordered(fn: Callable[[Any], Any], items: Sequence[Any], workers: int | None = None,
                scheduler: str | None = None, keys: Iterable[str] | None = None,
                on_done: Callable[[int], None] | None = None) -> list:
    """``[fn(x) for x in items]``, run as the module docstring says, in ``items`` order.

    ``keys``: one Dask key per item (distinct; default ``rigloop-job-<i>``), so a
    resubmitted job is recognised as the same (``pure=True``).  ``on_done(i)`` is
    called in this process as job ``i`` finishes (a progress bar).  An exception in a
    job propagates; SchedulerError: no dask.distributed, or no scheduler at that address."""
    results: list = [None] * len(items)
    if not items:
        return results
    if scheduler:
        return _dask(fn, items, workers, scheduler, keys, on_done)
    n = workers or os.cpu_count() or 1
    if n == 1:
        for i, x in enumerate(items):
            results[i] = fn(x)
            if on_done is not None:
                on_done(i)
        return results
    with ProcessPoolExecutor(max_workers=n) as ex:
        futs = {ex.submit(fn, x): i for i, x in enumerate(items)}
        for f in _done(futs):
            results[futs[f]] = f.result()
            if on_done is not None:
                on_done(futs[f])
    return results


def _dask(fn, items, workers, scheduler, keys, on_done) -> list:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as e:      # pinned in pyproject; a broken install
        raise SchedulerError(f"--scheduler needs dask.distributed ({e})") from e
    cluster = None
    try:
        if scheduler == "local":
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=10)
    except (OSError, TimeoutError) as e:
        if cluster is not None:
            cluster.close()
        raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler}: {e}. Start one "
                             "(dask scheduler; dask worker ADDRESS) or leave --scheduler out") from e
    results: list = [None] * len(items)
    try:
        key_list = list(keys) if keys is not None else [f"rigloop-job-{i}" for i in range(len(items))]
        futs = client.map(fn, list(items), pure=True, key=key_list)
        index = {f.key: i for i, f in enumerate(futs)}
        for f in as_completed(futs):
            results[index[f.key]] = f.result()
            if on_done is not None:
                on_done(index[f.key])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return results
