"""The reference path tracer (kernels/render.cl): progressive passes to a sample count or a time
budget, accumulated on the host in float64.

Deterministic for a seed: a pixel's samples are keyed by (seed, pixel, sample index), so the image
depends on the seed and the sample count only, whatever the pass size or device (beyond float
rounding).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
import pyopencl as cl

from ..core.rng import split_seed
from ..device import Runtime
from ..scene.camera import camera_vectors  # noqa: F401  (also this module's name for it)
from .device_scene import DeviceScene

LAYERS = ("beauty", "direct", "indirect", "glossy_indirect", "normal", "depth")
DEFAULT_MAX_DEPTH = 64  # Russian roulette ends paths long before; this only bounds the loop


@dataclass
class RenderResult:
    """Averaged buffers, (H, W, 3) float32 except depth (H, W), and what it took to make them."""

    layers: dict
    spp: int
    seconds: float
    rays: int
    seed: int
    device: str
    metadata: dict = field(default_factory=dict)

    @property
    def rays_per_second(self) -> float:
        return self.rays / self.seconds if self.seconds > 0 else 0.0


class PathTracer:
    """Progressive path tracing of one scene on one device.

    Parameters
    ----------
    rt : Runtime
    scene : Scene
    seed : int, default=0
    max_depth : int, default=64
        Bounces after the first hit at most (Russian roulette from the third).
    spp_per_pass : int, default=4
        Samples per pixel in one kernel launch.
    pixel_centres : bool, default=False
        Trace every sample through its pixel's centre instead of a point jittered over the
        pixel: the reference for methods that shade one view sample a pixel (a deep
        framebuffer, as animation relighting's), whose pixels are point samples, not box-filtered.
    """

    def __init__(self, rt: Runtime, scene, seed: int = 0, max_depth: int = DEFAULT_MAX_DEPTH,
                 spp_per_pass: int = 4, device_scene: Optional[DeviceScene] = None,
                 pixel_centres: bool = False):
        if max_depth < 0:
            raise ValueError(f"max_depth must be >= 0, got {max_depth}")
        if spp_per_pass < 1:
            raise ValueError(f"spp_per_pass must be >= 1, got {spp_per_pass}")
        self.rt, self.scene, self.seed = rt, scene, int(seed)
        split_seed(self.seed)
        self.max_depth, self.spp_per_pass = int(max_depth), int(spp_per_pass)
        self.dscene = device_scene if device_scene is not None else DeviceScene(rt, scene)
        cam = scene.camera
        self.width, self.height = cam.width, cam.height
        n = self.width * self.height
        mf = cl.mem_flags
        self._cam = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=camera_vectors(cam))
        self._out = [cl.Buffer(rt.ctx, mf.WRITE_ONLY, n * 12) for _ in range(5)]
        self._out.append(cl.Buffer(rt.ctx, mf.WRITE_ONLY, n * 4))
        self._rays = cl.Buffer(rt.ctx, mf.WRITE_ONLY, n * 4)
        self.pixel_centres = bool(pixel_centres)
        self._knl = rt.kernel("render.cl", "render_pass",
                              ("PT_PIXEL_CENTRE",) if self.pixel_centres else ())
        self._sum = {k: np.zeros((n, 3 if k != "depth" else 1)) for k in LAYERS}
        self.spp, self.rays, self.seconds = 0, 0, 0.0

    def _pass(self, spp: int) -> None:
        lo, hi = split_seed(self.seed)
        n = self.width * self.height
        self._knl(self.rt.queue, (n,), None, *self.dscene.args(), self._cam,
                  np.int32(self.width), np.int32(self.height), np.int32(0), np.int32(self.height),
                  np.uint32(lo), np.uint32(hi), np.uint32(self.spp), np.int32(spp),
                  np.int32(self.max_depth), *self._out, self._rays)
        host = [np.empty((n, 3), np.float32) for _ in range(5)] + [np.empty((n, 1), np.float32)]
        rays = np.empty(n, np.uint32)
        for h, d in zip(host, self._out):
            cl.enqueue_copy(self.rt.queue, h, d)
        cl.enqueue_copy(self.rt.queue, rays, self._rays)
        for k, h in zip(LAYERS, host):
            self._sum[k] += h.astype(np.float64) * spp
        self.spp += spp
        self.rays += int(rays.sum(dtype=np.int64))

    def run(self, spp: Optional[int] = None, seconds: Optional[float] = None,
            progress: Optional[Callable[[int, float], None]] = None) -> "RenderResult":
        """Render ``spp`` more samples per pixel, or passes until ``seconds`` have elapsed."""
        if (spp is None) == (seconds is None):
            raise ValueError("give exactly one of spp and seconds")
        if spp is not None and spp < 1:
            raise ValueError(f"spp must be >= 1, got {spp}")
        if seconds is not None and not seconds > 0:
            raise ValueError(f"seconds must be > 0, got {seconds}")
        t0 = time.perf_counter()
        done = 0
        while True:
            if spp is not None:
                step = min(self.spp_per_pass, spp - done)
                if step <= 0:
                    break
            else:
                if time.perf_counter() - t0 >= seconds and done > 0:
                    break
                step = self.spp_per_pass
            self._pass(step)
            done += step
            if progress:
                progress(done, time.perf_counter() - t0)
        self.seconds += time.perf_counter() - t0
        return self.result()

    def result(self) -> RenderResult:
        h, w = self.height, self.width
        layers = {}
        for k in LAYERS:
            img = (self._sum[k] / max(self.spp, 1)).astype(np.float32)
            layers[k] = img.reshape(h, w) if k == "depth" else img.reshape(h, w, 3)
        return RenderResult(layers, self.spp, self.seconds, self.rays, self.seed, self.rt.name,
                            {"integrator": "path", "max_depth": self.max_depth})


def render(rt: Runtime, scene, spp: Optional[int] = None, seconds: Optional[float] = None,
           seed: int = 0, progress=None, **options) -> RenderResult:
    """Path-trace ``scene`` to ``spp`` samples per pixel or for ``seconds``."""
    return PathTracer(rt, scene, seed=seed, **options).run(spp=spp, seconds=seconds,
                                                           progress=progress)
