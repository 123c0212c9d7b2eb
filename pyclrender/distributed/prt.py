"""The PRT precompute on Dask workers: every pass in blocks of vertices, a task a block.

:class:`DaskBlockExecutor` plugs into :meth:`pyclrender.prt.transfer.TransferRunner.run` (its
``executor``): the driver keeps the ``NAME.prt.partial`` folder, its checkpoint and the resume logic
of :func:`pyclrender.prt.storage.precompute_to_folder` unchanged, and writes each block's rows where
they belong as they come back. The mesh goes to every worker once per job and the earlier passes a
pass reads once per pass (:func:`.blocks.share`), never per task. A worker keeps one
:class:`~pyclrender.prt.transfer.TransferRunner` per job (its BVH, buffers and built programs).
A vertex's values depend only on (seed, vertex, pass), so the bytes do not depend on the blocks,
on which worker ran them or on how often a block was run.
"""
from __future__ import annotations

import math
import uuid
from typing import Iterator, Sequence

import numpy as np

from ..prt.mesh import PRTMesh
from ..prt.spec import TransferSpec
from ..prt.transfer import TransferRunner, batch_vertices_for
from .blocks import Progress, map_blocks, share
from .cluster import Cluster

BLOCKS_PER_WORKER = 6        # enough tasks a pass to balance the load and to lose little to a crash


def _runner(mesh: PRTMesh, digest: str, spec: TransferSpec, batch: int) -> TransferRunner:
    from .worker import cached, runtime
    return cached(("prt", digest, spec, batch),
                  lambda: TransferRunner(runtime(), mesh, spec, batch))


def _batch_task(spec: TransferSpec, n_vertices: int) -> int:
    from .worker import runtime
    return batch_vertices_for(runtime(), spec, n_vertices)


def _block_task(block: tuple, mesh: PRTMesh, digest: str, spec: TransferSpec, batch: int,
                name: str, prev: list, token: str) -> tuple:
    from .worker import DEVICE_LOCK
    v0, m = block
    with DEVICE_LOCK:
        return _runner(mesh, digest, spec, batch).compute_block(name, v0, m, prev, token)


class DaskBlockExecutor:
    """Blocks of a PRT pass on the workers of ``cluster``; ``progress(done, total, rate)``."""

    def __init__(self, cluster: Cluster, progress=None):
        self.cluster = cluster
        self.client = cluster.client
        self.device_name = f"{cluster.n_workers} Dask workers ({cluster.device_name})"
        self.progress = Progress(progress)
        self._mesh = None            # (digest, future) of the job's mesh on the workers

    def batch_vertices(self, spec: TransferSpec, n_vertices: int) -> int:
        """Vertices a launch, from a worker's device limits (the smallest over the workers)."""
        return int(self.client.submit(_batch_task, spec, n_vertices, pure=False).result())

    def block_vertices(self, runner: TransferRunner) -> int:
        nv, batch = runner.mesh.n_vertices, runner.batch
        per = math.ceil(nv / (BLOCKS_PER_WORKER * self.cluster.n_workers))
        return per if per <= batch else math.ceil(per / batch) * batch   # whole launches

    def map_blocks(self, runner: TransferRunner, name: str, blocks: list,
                   prev: Sequence[np.ndarray]) -> Iterator[tuple]:
        digest = runner.mesh.digest()
        if self._mesh is None or self._mesh[0] != digest:
            self._mesh = (digest, share(self.client, runner.mesh))
        prev_f = [share(self.client, np.array(a, np.float32)) for a in prev]
        token = uuid.uuid4().hex      # a new upload on the workers for every pass's inputs
        try:
            for (v0, m), (out, rays) in map_blocks(
                    self.client, _block_task, blocks, self._mesh[1], digest, runner.spec,
                    runner.batch, name, prev_f, token, progress=self.progress):
                yield v0, m, out, rays
        finally:
            self.progress.tick(final=True)
            for f in prev_f:
                f.release()
