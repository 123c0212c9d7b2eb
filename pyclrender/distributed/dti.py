"""The animation tensor's explored full rows on Dask workers, in blocks of frames x rows.

:class:`DaskTensorExecutor` plugs into :func:`pyclrender.animation.precompute.precompute_animation`
(its ``executor``): the driver keeps the ``NAME.dti`` folder, its stages and resume logic, and
writes a frame's explored rows once all its blocks are back. The scene, the gather samples, the
view samples and the plan go to the workers once per job (:func:`.blocks.share`), never per task;
a worker keeps one :class:`~pyclrender.animation.entries.FrameBuffers` per frame of the job (its
BVH and buffers) while its blocks arrive. Every tensor entry is one work-item of ``dti_rows``, a
pure function of (frame, view sample, gather), so the bytes do not depend on the blocks, on which
worker ran them or on how often a block was run.
"""
from __future__ import annotations

import math
import uuid
from typing import Iterator, Sequence

import numpy as np

from ..animation.entries import FrameBuffers
from ..animation.explore import explore_rows
from ..animation.samples import gather_frame
from .blocks import Progress, map_blocks, share
from .cluster import Cluster

BLOCKS_PER_WORKER = 6        # enough tasks to balance the load and to lose little to a crash
MIN_BLOCK_ROWS = 32          # below this a task costs more in scheduling than in rays


def _frame_buffers(scene, gathers, views: dict, t, token: str) -> FrameBuffers:
    from .worker import cached, runtime

    def make():
        frame = scene.at_frame(t)
        return FrameBuffers(runtime(), frame, views[t], gather_frame(frame, scene, gathers))
    return cached(("dti", token, t), make)


def _block_task(block: tuple, scene, gathers, views: dict, plan: dict, token: str) -> tuple:
    from .worker import DEVICE_LOCK
    t, r0, r1 = block
    with DEVICE_LOCK:
        return explore_rows(_frame_buffers(scene, gathers, views, t, token), plan[t][r0:r1])


def frame_blocks(plan: dict, frames: Sequence, n_workers: int) -> list:
    """(t, row0, row1) blocks, frame-major: about ``BLOCKS_PER_WORKER`` a worker over the job."""
    total = sum(len(plan[t]) for t in frames)
    per = max(MIN_BLOCK_ROWS, math.ceil(total / (BLOCKS_PER_WORKER * max(n_workers, 1))))
    return [(t, r0, min(r0 + per, len(plan[t]))) for t in frames
            for r0 in range(0, len(plan[t]), per)]


class DaskTensorExecutor:
    """Explored rows of the DTI precompute on the workers of ``cluster``;
    ``progress(done, total, rate)`` as for :class:`.prt.DaskBlockExecutor`."""

    def __init__(self, cluster: Cluster, progress=None):
        self.cluster = cluster
        self.client = cluster.client
        self.progress = Progress(progress)

    def explore(self, scene, gathers, views: dict, plan: dict,
                frames: Sequence) -> Iterator[tuple]:
        """(t, V uint8 (len(plan[t]), N), rays) for each of ``frames``, as each frame completes."""
        views_f = share(self.client, {t: views[t] for t in frames})
        plan_f = share(self.client, {t: plan[t] for t in frames})
        shared = [share(self.client, scene), share(self.client, gathers), views_f, plan_f]
        token = uuid.uuid4().hex          # the job's FrameBuffers in the workers' caches
        blocks = frame_blocks(plan, frames, self.cluster.n_workers)
        left = {t: 0 for t in frames}
        for t, _, _ in blocks:
            left[t] += 1
        parts = {t: {} for t in frames}
        try:
            for (t, r0, _), (V, rays) in map_blocks(self.client, _block_task, blocks, *shared,
                                                    token, progress=self.progress):
                parts[t][r0] = (V, rays)
                left[t] -= 1
                if left[t] == 0:
                    done = parts.pop(t)
                    got = [done[k] for k in sorted(done)]
                    n = len(gathers.tri)
                    V = (np.concatenate([v for v, _ in got]) if got
                         else np.zeros((0, n), np.uint8))
                    yield t, V, sum(r for _, r in got)
            for t in [t for t in frames if left[t] == 0 and t in parts]:   # frames with no rows
                parts.pop(t)
                yield t, np.zeros((0, len(gathers.tri)), np.uint8), 0
        finally:
            self.progress.tick(final=True)
            for f in shared:
                f.release()
