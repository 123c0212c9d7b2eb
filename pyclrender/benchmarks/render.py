"""``pyclrender bench render``: samples per second of the path tracer on each built-in scene.

Each scene is rendered once to warm up (program build, BVH upload), then timed over several runs
of the same sample count; the table gives medians. Mitsuba XML files given with ``--xml`` are
timed too, and, with the ``[mitsuba]`` extra, so is Mitsuba 3 on the same file, camera,
resolution and spp in the same run (its warm-up run includes its JIT compilation).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..device import Runtime
from ..integrators.device_scene import DeviceScene
from ..integrators.pathtracer import DEFAULT_MAX_DEPTH, PathTracer
from ..scene import list_builtin_scenes, load_scene
from .timing import median_seconds

COLUMNS = ("scene", "width", "height", "triangles", "spp", "seconds", "samples_per_s",
           "mrays_per_s", "build_s", "device", "renderer")


def bench_mitsuba(path, camera, spp: int, repeats: int) -> dict:
    """Mitsuba 3's median seconds for ``spp`` samples of scene file ``path`` through ``camera``."""
    import mitsuba as mi

    from .mitsuba_compare import mitsuba_sensor, mitsuba_status

    ok, variant = mitsuba_status()
    if not ok:
        raise RuntimeError(variant)
    scene = mi.load_file(str(path))
    sensor = mitsuba_sensor(camera, spp)
    seeds = []

    def one():
        np.asarray(mi.render(scene, sensor=sensor, spp=spp, seed=len(seeds)))
        seeds.append(0)
    t0 = time.perf_counter()
    med, _, _ = median_seconds(one, repeats)
    return {"seconds": med, "build_s": time.perf_counter() - t0 - med * repeats,
            "renderer": f"mitsuba {mi.__version__} {variant}"}


def bench_render(rt: Runtime, size: int = 128, spp: int = 16, repeats: int = 3,
                 xml=(), builtin: bool = True) -> list:
    from .mitsuba_compare import mitsuba_status

    rows = []
    jobs = [(name, load_scene(name), None) for name in (list_builtin_scenes() if builtin else [])]
    for path in xml:
        jobs.append((Path(path).stem, load_scene(path), path))
    for name, scene, path in jobs:
        scene = scene.with_resolution(size, size)
        depth = scene.max_depth if scene.max_depth is not None else DEFAULT_MAX_DEPTH
        t0 = time.perf_counter()
        dscene = DeviceScene(rt, scene)
        build = time.perf_counter() - t0
        rays = []

        def one():
            pt = PathTracer(rt, scene, seed=len(rays), device_scene=dscene, spp_per_pass=spp,
                            max_depth=depth)
            rays.append(pt.run(spp=spp).rays)
        med, _, _ = median_seconds(one, repeats)
        samples = size * size * spp
        rows.append({"scene": name, "width": size, "height": size,
                     "triangles": scene.n_triangles, "spp": spp, "seconds": med,
                     "samples_per_s": samples / med, "mrays_per_s": rays[-1] / med / 1e6,
                     "build_s": build, "device": rt.name, "renderer": "pyclrender"})
        if path is not None and mitsuba_status()[0]:
            m = bench_mitsuba(path, scene.camera, spp, repeats)
            rows.append({**rows[-1], **m, "samples_per_s": samples / m["seconds"],
                         "mrays_per_s": float("nan"), "device": "cpu (Dr.Jit)"})
    return rows
