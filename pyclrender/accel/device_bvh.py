"""A BVH in OpenCL buffers and the batched traversal kernels of ``kernels/traverse.cl``.

Later kernels (path tracer, PRT visibility) take :attr:`DeviceBVH.nodes`, :attr:`~DeviceBVH.verts`
and :attr:`~DeviceBVH.tri_ids` as arguments and call ``bvh_closest_hit`` / ``bvh_any_hit`` from
``kernels/bvh.h``.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import pyopencl as cl

from ..core.launch import global_size, local_size_for
from ..device import Runtime
from ..selfcheck import check
from .bvh import BVH, NODE_DTYPE, STACK_SIZE, build_bvh
from .rays import BruteForceBackend, Hits, Limit, check_rays, hit_disagreements

# Device bytes a ray needs at most: origin, direction, tmin, tmax, t, triangle id, (u, v).
_BYTES_PER_RAY = 12 + 12 + 4 + 4 + 4 + 4 + 8
# The largest single per-ray buffer (origins or directions), which max_mem_alloc_size limits.
_LARGEST_PER_RAY = 12


# Work-group size when the caller names none: on PoCL the driver's own choice measured 1.5-2x
# slower on the horse; 64 suits GPUs too. Results do not depend on it.
DEFAULT_LOCAL_SIZE = 64


def _local_size(rt: Runtime, knl, requested: Optional[int]) -> Optional[tuple]:
    if requested is None:
        limit = knl.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, rt.device)
        requested = min(DEFAULT_LOCAL_SIZE, int(limit))
    return local_size_for(rt, knl, requested)


def max_batch_rays(rt: Runtime) -> int:
    """Rays per launch that the device's allocation limit and a quarter of its memory allow."""
    by_alloc = int(rt.device.max_mem_alloc_size) // _LARGEST_PER_RAY
    by_memory = int(rt.device.global_mem_size) // 4 // _BYTES_PER_RAY
    return max(1, min(by_alloc, by_memory, 1 << 24))


class DeviceBVH:
    """Closest and any hit in OpenCL on a host-built :class:`~pyclrender.accel.bvh.BVH`.

    Parameters
    ----------
    rt : Runtime
        Device to hold the buffers and run the kernels.
    bvh : BVH
        From :func:`~pyclrender.accel.bvh.build_bvh`; its depth must fit the kernel's stack.
    """

    def __init__(self, rt: Runtime, bvh: BVH):
        if bvh.depth > STACK_SIZE - 1:
            raise ValueError(f"bvh.depth {bvh.depth} exceeds the traversal stack ({STACK_SIZE})")
        self.rt, self.bvh = rt, bvh
        self.nodes = self.verts = self.tri_ids = None
        if bvh.n_tris:
            mf = cl.mem_flags
            ro = mf.READ_ONLY | mf.COPY_HOST_PTR
            self.nodes = cl.Buffer(rt.ctx, ro, hostbuf=np.ascontiguousarray(bvh.nodes, NODE_DTYPE))
            self.verts = cl.Buffer(rt.ctx, ro, hostbuf=np.ascontiguousarray(
                bvh.tri_verts, np.float32).reshape(-1))
            self.tri_ids = cl.Buffer(rt.ctx, ro,
                                     hostbuf=np.ascontiguousarray(bvh.tri_ids, np.int32))

    @classmethod
    def from_triangles(cls, rt: Runtime, tris: np.ndarray, **build_args) -> "DeviceBVH":
        """Build the BVH of a soup (n_tris, 3, 3) on the host and upload it."""
        return cls(rt, build_bvh(tris, **build_args))

    def _batches(self, orig, dirs, tmin, tmax, batch_size):
        """Yield (slice, device buffers) per batch; tmin/tmax scalars become 1-float buffers."""
        n = len(orig)
        step = int(batch_size) if batch_size is not None else max_batch_rays(self.rt)
        if step < 1:
            raise ValueError(f"batch_size must be at least 1, got {batch_size}")
        mf = cl.mem_flags
        ro = mf.READ_ONLY | mf.COPY_HOST_PTR
        per_ray = tmin.ndim == 1 or tmax.ndim == 1
        lo = np.broadcast_to(tmin, (n,)) if per_ray else tmin.reshape(1)
        hi = np.broadcast_to(tmax, (n,)) if per_ray else tmax.reshape(1)
        for s in range(0, n, step):
            sl = slice(s, min(n, s + step))
            t_sl = sl if per_ray else slice(0, 1)
            bufs = [cl.Buffer(self.rt.ctx, ro, hostbuf=np.ascontiguousarray(a[x], np.float32))
                    for a, x in ((orig, sl), (dirs, sl), (lo, t_sl), (hi, t_sl))]
            yield sl, bufs, np.uint32(1 if per_ray else 0)

    def closest_hit(self, orig, dirs, tmin: Limit = 0.0, tmax: Limit = np.inf,
                    batch_size: Optional[int] = None, local_size: Optional[int] = None) -> Hits:
        """Closest hits of rays ``orig + t dirs``, t in (tmin, tmax); see :mod:`.rays`."""
        orig, dirs, tmin, tmax = check_rays(orig, dirs, tmin, tmax)
        n = len(orig)
        out = Hits.misses(n)
        if n == 0 or self.nodes is None:
            return out
        knl = self.rt.kernel("traverse.cl", "trace_closest")
        ls = _local_size(self.rt, knl, local_size)
        uv = np.empty((n, 2), np.float32)
        mf = cl.mem_flags
        q = self.rt.queue
        for sl, (d_o, d_d, d_lo, d_hi), stride in self._batches(orig, dirs, tmin, tmax, batch_size):
            m = sl.stop - sl.start
            d_t = cl.Buffer(self.rt.ctx, mf.WRITE_ONLY, 4 * m)
            d_tri = cl.Buffer(self.rt.ctx, mf.WRITE_ONLY, 4 * m)
            d_uv = cl.Buffer(self.rt.ctx, mf.WRITE_ONLY, 8 * m)
            knl(q, (global_size(m, ls),), ls, np.uint32(m), self.nodes, self.verts, self.tri_ids,
                d_o, d_d, d_lo, d_hi, stride, d_t, d_tri, d_uv)
            cl.enqueue_copy(q, out.t[sl], d_t)
            cl.enqueue_copy(q, out.tri[sl], d_tri)
            cl.enqueue_copy(q, uv[sl], d_uv)
        out.u[:], out.v[:] = uv[:, 0], uv[:, 1]
        return out

    def any_hit(self, orig, dirs, tmin: Limit = 0.0, tmax: Limit = np.inf,
                batch_size: Optional[int] = None, local_size: Optional[int] = None) -> np.ndarray:
        """Whether anything is hit with t in (tmin, tmax): shadow rays, early exit."""
        orig, dirs, tmin, tmax = check_rays(orig, dirs, tmin, tmax)
        n = len(orig)
        occluded = np.zeros(n, np.uint8)
        if n == 0 or self.nodes is None:
            return occluded.astype(bool)
        knl = self.rt.kernel("traverse.cl", "trace_any")
        ls = _local_size(self.rt, knl, local_size)
        q = self.rt.queue
        for sl, (d_o, d_d, d_lo, d_hi), stride in self._batches(orig, dirs, tmin, tmax, batch_size):
            m = sl.stop - sl.start
            d_occ = cl.Buffer(self.rt.ctx, cl.mem_flags.WRITE_ONLY, m)
            knl(q, (global_size(m, ls),), ls, np.uint32(m), self.nodes, self.verts,
                d_o, d_d, d_lo, d_hi, stride, d_occ)
            cl.enqueue_copy(q, occluded[sl], d_occ)
        return occluded.astype(bool)


def random_soup(rng: np.random.Generator, n_tris: int, size: float = 0.3) -> np.ndarray:
    """Small random triangles in the unit cube: the test scene of the selfcheck and tests."""
    centre = rng.uniform(0, 1, (n_tris, 1, 3))
    return (centre + rng.uniform(-size, size, (n_tris, 3, 3)) * 0.5).astype(np.float32)


@check("accel: BVH traversal vs brute force")
def _check_traversal(rt: Runtime) -> tuple:
    rng = np.random.default_rng(3)
    n_tris, n_rays = (60, 64) if rt.oclgrind else (400, 4096)
    tris = random_soup(rng, n_tris)
    orig = rng.uniform(-0.5, 1.5, (n_rays, 3)).astype(np.float32)
    dirs = (rng.uniform(0, 1, (n_rays, 3)) - orig).astype(np.float32)
    got = DeviceBVH.from_triangles(rt, tris).closest_hit(orig, dirs)
    want = BruteForceBackend(tris).closest_hit(orig, dirs)
    return float(np.count_nonzero(hit_disagreements(got, want))), 0.0
