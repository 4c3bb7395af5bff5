"""``gcs sweep ... --dask SCHEDULER``: the sweep's batches as tasks of a Dask cluster.

Why Dask (``distributed``): it is pure Python from PyPI; a cluster is two commands on any
machines (``dask scheduler``, then ``dask worker tcp://HOST:8786`` on each), and its futures
are concurrent.futures', which the local sweep already uses, so a batch is the same call
(:func:`gcs.tools.sweep.fly_runs`) in a process here or on a worker there. Ray would add its own
object store and per-node daemons (and wheels of hundreds of MB) for tasks that exchange a
few kB each way. The batches are cut as for the local sweep, by the cluster's worker
threads; a run's figures do not depend on its batch (gcs.sim.lockstep), so ``sweep.json`` is
the local sweep's but for its wall time. The mission travels with the tasks
(:class:`gcs.tools.sweep.MissionSource`): the workers need ``tcpf-gcs`` installed, not the file.
Optional: ``pip install 'tcpf-gcs[dask]'``.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable
from contextlib import ExitStack
from typing import Any

__all__ = ["DaskError", "on_dask", "CONNECT_TIMEOUT_S"]

CONNECT_TIMEOUT_S = 10.0
"""How long a scheduler and its first worker are waited for."""


class DaskError(RuntimeError):
    """The cluster cannot be used: said in one line."""


def on_dask(
    stack: ExitStack,
    address: str,
    work: list[Any],
    batches: Callable[[list[Any], int], list[list[int]]],
    progress: Callable[[int, int], None] | None,
) -> tuple[int, list[tuple[int, dict[str, Any]]]]:
    """The batches of ``work`` on the cluster at ``address``: (the worker threads the batches
    were cut for, (index in ``work``, figures) of every run)."""
    try:
        from distributed import Client, Queue
    except ImportError:
        raise DaskError(
            "--dask needs the distributed package: pip install 'tcpf-gcs[dask]'"
        ) from None
    from gcs.tools.sweep import BatchProgress, fly_runs

    try:
        client = stack.enter_context(
            Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        )
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        raise DaskError(
            f"--dask {address}: no scheduler with a worker answered within "
            f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__})"
        ) from None
    workers = client.scheduler_info()["workers"].values()
    n_jobs = max(1, sum(int(w["nthreads"]) for w in workers))
    parts = batches(work, n_jobs)
    tag = uuid.uuid4().hex[:8]
    queue = Queue(f"gcs-sweep-progress-{tag}", client=client) if progress else None
    futures = [
        client.submit(
            fly_runs, [work[k] for k in part], queue, b, key=f"gcs-sweep-{tag}-{b}", pure=False
        )
        for b, part in enumerate(parts)
    ]
    out: list[tuple[int, dict[str, Any]]] = []
    shown = BatchProgress(parts, len(work), progress)
    pending = set(range(len(parts)))
    while pending:
        for b in [b for b in pending if futures[b].done()]:
            out += zip(parts[b], futures[b].result(), strict=True)  # a task's error raises here
            shown.moved(b, 1.0)
            pending.discard(b)
        if queue is not None:
            for b, f in queue.get(batch=True):
                shown.moved(b, f)
        shown.report()
        if pending:
            time.sleep(0.1)
    return n_jobs, out
