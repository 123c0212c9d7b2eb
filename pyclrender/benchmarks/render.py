"""``pyclrender bench render``: samples per second of the path tracer on each built-in scene.

Each scene is rendered once to warm up (program build, BVH upload), then timed over several runs
of the same sample count; the table gives medians.
"""
from __future__ import annotations

import time

from ..device import Runtime
from ..integrators.device_scene import DeviceScene
from ..integrators.pathtracer import PathTracer
from ..scene import list_builtin_scenes, load_scene
from .timing import median_seconds

COLUMNS = ("scene", "width", "height", "triangles", "spp", "seconds", "samples_per_s",
           "mrays_per_s", "build_s", "device")


def bench_render(rt: Runtime, size: int = 128, spp: int = 16, repeats: int = 3) -> list:
    rows = []
    for name in list_builtin_scenes():
        scene = load_scene(name).with_resolution(size, size)
        t0 = time.perf_counter()
        dscene = DeviceScene(rt, scene)
        build = time.perf_counter() - t0
        rays = []

        def one():
            pt = PathTracer(rt, scene, seed=len(rays), device_scene=dscene, spp_per_pass=spp)
            rays.append(pt.run(spp=spp).rays)
        med, _, _ = median_seconds(one, repeats)
        samples = size * size * spp
        rows.append({"scene": name, "width": size, "height": size,
                     "triangles": scene.n_triangles, "spp": spp, "seconds": med,
                     "samples_per_s": samples / med, "mrays_per_s": rays[-1] / med / 1e6,
                     "build_s": build, "device": rt.name})
    return rows
