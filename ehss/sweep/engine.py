"""The cases as ``dask.distributed`` tasks, a batch of cases per task.

By default on a :class:`~dask.distributed.LocalCluster` of this machine: one worker process
per core (``workers``), one thread each (a case's set-up and figures are Python, under the GIL);
with ``scheduler`` on the existing cluster at that address, which is left as it was. Every
worker imports ehss, loads the C loop once (:mod:`ehss.sweep.cases`) and runs its batches.

Batch size (:func:`batch_size`): a case of a three-period sine (both compensator settings)
costs about 45 ms in the C loop (docs/sweep.md), a Dask task a few milliseconds to schedule,
so even one case per task would keep the overhead to several per cent; the batches are
made larger to keep the number of tasks and result files small: about four batches per worker
(so that the workers finish together and the progress bar moves), at most :data:`BATCH_MAX`
cases (an interrupted sweep loses at most one batch per worker).

A worker that dies (its process killed, or crashed) has its batch run again on another, as
Dask does; a batch that kills every worker that tries it (Dask's ``allowed-failures``) ends the
sweep with a line naming its cases, the finished batches kept for ``--resume``.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Callable, Iterator, Sequence

from ehss.config.errors import EhssError

from .cases import Job, run_batch
from .spec import Value

BATCH_MAX = 25
BATCHES_PER_WORKER = 4

Batch = list[tuple[int, dict[str, Value]]]


def batch_size(n_cases: int, workers: int) -> int:
    return max(1, min(BATCH_MAX, math.ceil(n_cases / (BATCHES_PER_WORKER * max(1, workers)))))


def batches(cases: Sequence[tuple[int, dict[str, Value]]], size: int) -> list[Batch]:
    return [list(cases[i:i + size]) for i in range(0, len(cases), size)]


def _client(scheduler: str | None, workers: int) -> Any:
    from dask.distributed import Client, LocalCluster
    if scheduler:
        try:
            return Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:
            raise EhssError(f"--scheduler {scheduler}: cannot connect: {e}") from None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=logging.ERROR)
    return Client(cluster)


def run_on_dask(job: Job, cases: Sequence[tuple[int, dict[str, Value]]], *,
                scheduler: str | None, workers: int,
                on_start: Callable[[int, int], None] | None = None
                ) -> Iterator[list[dict[str, Any]]]:
    """The rows of each batch as it finishes (any order). ``on_start(workers, batch)`` is told
    the cluster's worker count and the batch size before the first task is sent."""
    from dask.distributed import KilledWorker, as_completed
    client = _client(scheduler, workers)
    try:
        n_workers = len(client.scheduler_info().get("workers", {})) or workers
        size = batch_size(len(cases), n_workers)
        if on_start:
            on_start(n_workers, size)
        job_f = client.scatter(job, broadcast=True)
        futures = {client.submit(run_batch, job_f, b, pure=False): b
                   for b in batches(cases, size)}
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except KilledWorker:
                first, last = futures[fut][0][0], futures[fut][-1][0]
                raise EhssError(f"the batch of cases {first}..{last} killed every Dask worker "
                                "that ran it (a crash in a run, or out of memory); the "
                                "batches finished so far are kept: run again with --resume"
                                ) from None
    finally:
        cluster = None if scheduler else client.cluster
        client.close()
        if cluster is not None:
            cluster.close()
