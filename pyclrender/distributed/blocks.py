"""The block-task layer: one function over a list of blocks on the workers, results handed back
as they finish, with progress across workers (tasks done, rate).

A block is any picklable description of a unit (rows of a PRT pass, a shard of LPCA data, a group
of clusters); ``shared`` arguments are sent to the workers once (:func:`share`), not per task. The
caller places each result by its block, so the order of completion never reaches the output. A
task whose worker dies is run again elsewhere by Dask (up to ``distributed.scheduler.
allowed-failures`` times); since a task is a pure function of its block and the shared inputs,
the rerun gives the same bytes.
"""
from __future__ import annotations

import time
import warnings
from typing import Callable, Iterator, Optional, Sequence

from .cluster import DistributedError


class Progress:
    """Tasks done and their rate across all workers, reported to ``callback(done, total, rate)``
    at most every ``every`` seconds (and at the end)."""

    def __init__(self, callback: Optional[Callable[[int, int, float], None]] = None,
                 every: float = 1.0):
        self.callback, self.every = callback, every
        self.done = self.total = 0
        self.t0 = time.perf_counter()
        self._last = 0.0

    def add(self, n: int) -> None:
        self.total += n

    def tick(self, final: bool = False) -> None:
        self.done += 0 if final else 1
        now = time.perf_counter()
        if self.callback and (final or now - self._last >= self.every):
            self._last = now
            self.callback(self.done, self.total, self.done / max(now - self.t0, 1e-9))


def _hold(value):
    return value


def share(client, value):
    """``value`` on the cluster once, as the result of a task that holds it; pass the returned
    future to tasks, and workers fetch it from each other. Unlike ``client.scatter``, it survives
    the death of the worker holding it: the scheduler keeps the task and runs it again elsewhere."""
    with warnings.catch_warnings():          # "large object in task graph": sent once, on purpose
        warnings.simplefilter("ignore", UserWarning)
        return client.submit(_hold, value, pure=False)


def map_blocks(client, fn: Callable, blocks: Sequence, *shared,
               progress: Optional[Progress] = None,
               prefer: Optional[Sequence[str]] = None) -> Iterator[tuple]:
    """(block, fn(block, *shared)) for every block, in the order they finish.

    ``shared`` may hold futures from :func:`share`; Dask resolves them on the worker.
    ``prefer``: worker addresses; block i goes preferably to ``prefer[i % len(prefer)]`` (a
    worker that keeps that block's data from the last round), else to any worker.
    A task that fails raises here, as :class:`DistributedError` when its workers kept dying.
    """
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    def submit(i, b):
        if not prefer:
            return client.submit(fn, b, *shared, pure=False)
        return client.submit(fn, b, *shared, pure=False, workers=[prefer[i % len(prefer)]],
                             allow_other_workers=True)
    futures = {submit(i, b): b for i, b in enumerate(blocks)}
    if progress is not None:
        progress.add(len(futures))
    try:
        for fut, result in as_completed(list(futures), with_results=True):
            if progress is not None:
                progress.tick()
            yield futures[fut], result
    except KilledWorker as exc:
        raise DistributedError(f"a task kept killing its workers ({exc}); see the workers' logs"
                               ) from None
    finally:
        for fut in futures:
            fut.release()
