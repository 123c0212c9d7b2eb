"""Host side of ``kernels/glossy.cl``: the G-buffer of shading points, batched radiance sampling
(the kernel every caching method fills its records with), and the MC baseline for the glossy term.

The glossy term at a shading point is the indirect light reflected by the glossy lobe there,
L_o = ∫ f_glossy(ω_i, ω_o) cos θ_i L_ind(ω_i) dω_i, where L_ind is the light reflected at the hit
of ω_i (direct light at that hit by light sampling plus path continuation; not its emission).
The path tracer's ``glossy_indirect`` buffer estimates the same term.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import pyopencl as cl

from ..core.lattice import lattice_generator
from ..core.rng import split_seed
from ..device import Runtime
from .device_scene import DeviceScene
from .pathtracer import DEFAULT_MAX_DEPTH, camera_vectors

# Bytes of device memory one ray of radiance_batch needs: origin, normal, direction, id, sample,
# radiance, distance, ray count.
_BYTES_PER_RAY = 12 * 3 + 4 + 4 + 12 + 4 + 4


@dataclass
class GBuffer:
    """First hits of the pixel-centre camera rays, flat over pixels (row-major, row 0 at top)."""

    width: int
    height: int
    position: np.ndarray      # (n, 3) float32
    shading_normal: np.ndarray
    geometric_normal: np.ndarray
    wo: np.ndarray            # (n, 3) unit, towards the camera
    distance: np.ndarray      # (n,) inf on a miss
    material: np.ndarray      # (n,) int32, -1 on a miss

    @property
    def n(self) -> int:
        return self.width * self.height

    @property
    def hit(self) -> np.ndarray:
        return self.material >= 0


@dataclass
class GlossyResult:
    """One method's estimate of the glossy term and what it cost (see ``bench glossy``)."""

    method: str
    image: np.ndarray          # (H, W, 3) float32
    seconds: float
    rays: int
    records: int = 0
    samples_per_record: float = 0.0
    hit_rate: float = 0.0
    peak_mem_mb: float = 0.0
    parameters: dict = field(default_factory=dict)


def compute_gbuffer(dscene: DeviceScene, camera=None) -> GBuffer:
    rt = dscene.rt
    cam = camera or dscene.scene.camera
    w, h = cam.width, cam.height
    n = w * h
    mf = cl.mem_flags
    d_cam = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=camera_vectors(cam))
    host = [np.empty((n, 3), np.float32) for _ in range(4)]
    dist = np.empty(n, np.float32)
    mat = np.empty(n, np.int32)
    bufs = [cl.Buffer(rt.ctx, mf.WRITE_ONLY, a.nbytes) for a in (*host, dist, mat)]
    rt.kernel("glossy.cl", "gbuffer")(rt.queue, (n,), None, *dscene.args(), d_cam, np.int32(w),
                                      np.int32(h), *bufs)
    for a, b in zip((*host, dist, mat), bufs):
        cl.enqueue_copy(rt.queue, a, b)
    return GBuffer(w, h, *host, dist, mat)


def max_rays_per_batch(rt: Runtime) -> int:
    by_alloc = int(rt.device.max_mem_alloc_size) // 12
    by_mem = int(rt.device.global_mem_size) // 4 // _BYTES_PER_RAY
    return max(1, min(by_alloc, by_mem, 1 << 22))


def check_secondary(splits: int, light_samples: int) -> tuple:
    """(splits, light_samples) as ints >= 1, else a ValueError naming the bad one."""
    for name, v in (("splits", splits), ("light_samples", light_samples)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 1024:
            raise ValueError(f"{name} must be an integer in [1, 1024], got {v!r}")
    return int(splits), int(light_samples)


def radiance_batch(dscene: DeviceScene, origins, normals, directions, ids, samples, seed: int = 0,
                   max_depth: int = DEFAULT_MAX_DEPTH, batch: Optional[int] = None,
                   splits: int = 1, light_samples: int = 1) -> tuple:
    """Incoming indirect radiance along rays leaving surface points.

    Parameters
    ----------
    origins, normals, directions : array-like of shape (n, 3)
        Ray origins on surfaces, their geometric normals (the origin is offset to the side of the
        direction), unit directions.
    ids, samples : array-like of shape (n,), uint32
        Random stream of each ray (a record or pixel id) and its sample index in that stream:
        the same (seed, id, sample) gives the same value in any batch.
    splits, light_samples : int
        The secondary estimator at each ray's hit: the mean of ``splits`` continuations that
        share the ray, each with ``light_samples`` light samples there (1, 1: one path).

    Returns
    -------
    L : ndarray (n, 3) float32, t : ndarray (n,) float32 (inf on a miss), rays : int
    """
    rt = dscene.rt
    o = np.ascontiguousarray(origins, np.float32).reshape(-1, 3)
    nrm = np.ascontiguousarray(normals, np.float32).reshape(-1, 3)
    d = np.ascontiguousarray(directions, np.float32).reshape(-1, 3)
    ids = np.ascontiguousarray(ids, np.uint32).reshape(-1)
    samples = np.ascontiguousarray(samples, np.uint32).reshape(-1)
    n = len(o)
    splits, light_samples = check_secondary(splits, light_samples)
    if not (len(nrm) == len(d) == len(ids) == len(samples) == n):
        raise ValueError("origins, normals, directions, ids and samples must have one row per ray")
    L = np.zeros((n, 3), np.float32)
    t = np.full(n, np.inf, np.float32)
    total = 0
    if n == 0:
        return L, t, 0
    lo, hi = split_seed(seed)
    step = batch or max_rays_per_batch(rt)
    knl = rt.kernel("glossy.cl", "radiance_batch")
    mf = cl.mem_flags
    for a in range(0, n, step):
        b = min(n, a + step)
        m = b - a
        ins = [cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=x[a:b])
               for x in (o, nrm, d, ids, samples)]
        d_L = cl.Buffer(rt.ctx, mf.WRITE_ONLY, m * 12)
        d_t = cl.Buffer(rt.ctx, mf.WRITE_ONLY, m * 4)
        d_r = cl.Buffer(rt.ctx, mf.WRITE_ONLY, m * 4)
        knl(rt.queue, (m,), None, *dscene.args(), np.int32(m), *ins, np.uint32(lo), np.uint32(hi),
            np.int32(max_depth), np.int32(splits), np.int32(light_samples), d_L, d_t, d_r)
        rays = np.empty(m, np.uint32)
        cl.enqueue_copy(rt.queue, L[a:b], d_L)
        cl.enqueue_copy(rt.queue, t[a:b], d_t)
        cl.enqueue_copy(rt.queue, rays, d_r)
        total += int(rays.sum(dtype=np.int64))
    return L, t, total


def glossy_mc(dscene: DeviceScene, gbuf: GBuffer, n_dirs: int, seed: int = 0, sample0: int = 0,
              max_depth: int = DEFAULT_MAX_DEPTH, splits: int = 1,
              light_samples: int = 1, stratified: bool = False) -> GlossyResult:
    """MC BRDF importance sampling of the glossy term with ``n_dirs`` rays per shading point;
    ``splits`` and ``light_samples``: the secondary estimator at each ray's hit (see
    :func:`radiance_batch`). ``stratified``: the point's n_dirs directions are a randomly
    shifted rank-1 lattice through the lobe's sampling (:mod:`pyclrender.core.lattice`; still
    unbiased), not independent draws; a call with another ``sample0`` adds an independent
    lattice (its own random shift), so batches still combine by their counts."""
    if n_dirs < 1:
        raise ValueError(f"n_dirs must be >= 1, got {n_dirs}")
    splits, light_samples = check_secondary(splits, light_samples)
    rt = dscene.rt
    t0 = time.perf_counter()
    lo, hi = split_seed(seed)
    mf = cl.mem_flags
    ins = [cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(x))
           for x in (gbuf.position, gbuf.shading_normal, gbuf.geometric_normal, gbuf.wo,
                     gbuf.material)]
    out = np.empty((gbuf.n, 3), np.float32)
    rays = np.empty(gbuf.n, np.uint32)
    d_out = cl.Buffer(rt.ctx, mf.WRITE_ONLY, out.nbytes)
    d_rays = cl.Buffer(rt.ctx, mf.WRITE_ONLY, rays.nbytes)
    rt.kernel("glossy.cl", "glossy_mc")(
        rt.queue, (gbuf.n,), None, *dscene.args(), np.int32(gbuf.n), *ins, np.int32(n_dirs),
        np.uint32(sample0), np.uint32(lo), np.uint32(hi), np.int32(max_depth), np.int32(splits),
        np.int32(light_samples), np.uint32(lattice_generator(n_dirs) if stratified else 0),
        d_out, d_rays)
    cl.enqueue_copy(rt.queue, out, d_out)
    cl.enqueue_copy(rt.queue, rays, d_rays)
    return GlossyResult("mc", out.reshape(gbuf.height, gbuf.width, 3), time.perf_counter() - t0,
                        int(rays.sum(dtype=np.int64)),
                        parameters={"rays_per_point": n_dirs, "splits": splits,
                                    "light_samples": light_samples, "stratified": stratified})
