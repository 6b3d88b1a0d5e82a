"""Run wrench jobs on Dask (``fpr-wrench map`` and ``fpr-wrench design``).

The same execution path as the simulator's campaigns (``fpr-sitl campaign``,
:mod:`sitl.campaign`): an embedded ``dask.distributed.LocalCluster`` of
single-threaded worker processes by default, any scheduler with
``--scheduler tcp://HOST:PORT``; ``workers == 1`` without a scheduler runs in
this process. A task whose worker dies is rescheduled by the scheduler; a
task that raises is retried ``retries`` times. Results come back in job order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

__all__ = ["run_jobs"]

T = TypeVar("T")


def run_jobs(
    fn: Callable[..., T],
    jobs: Sequence[Any],
    shared: Any = None,
    workers: int = 2,
    scheduler: str | None = None,
    advance: Callable[[], None] | None = None,
    retries: int = 2,
    name: str = "wrench",
) -> list[T]:
    """``[fn(shared, job) for job in jobs]``, on Dask unless ``workers == 1`` and no scheduler.

    ``shared`` (e.g. the robot parameters) is sent to every worker once;
    ``advance`` is called once per finished job (progress bars).
    """
    if scheduler is None and workers <= 1:
        out = []
        for j in jobs:
            out.append(fn(shared, j))
            if advance is not None:
                advance()
        return out
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        client = Client(scheduler, timeout=30)
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    try:
        sh = client.scatter(shared, broadcast=True) if shared is not None else None
        futures = [client.submit(fn, sh, j, key=f"{name}-{k}", retries=retries, pure=False)
                   for k, j in enumerate(jobs)]
        index = {f.key: k for k, f in enumerate(futures)}
        results: list[Any] = [None] * len(jobs)
        for fut in as_completed(futures):
            results[index[fut.key]] = fut.result()
            if advance is not None:
                advance()
        return results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
