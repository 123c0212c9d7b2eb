"""Selfchecks of the integrator kernels against analytic answers."""
from __future__ import annotations

import numpy as np

from ..core.structs import layout_mismatches
from ..device import Runtime
from ..scene.builder import SceneBuilder
from ..scene.camera import Camera
from ..scene.materials import lambert
from ..scene.shapes import cube
from ..selfcheck import check
from .device_scene import LIGHT_DTYPE
from .pathtracer import render


def closed_box_scene(albedo: float = 0.5, emission: float = 0.5, size: int = 8):
    """A camera inside a cube whose inward-facing Lambert walls all emit: L = Le / (1 - albedo)."""
    b = SceneBuilder("closed-box")
    b.add_material(lambert("wall", albedo))
    v, t, _ = cube()
    b.add_mesh("box", v, t[:, ::-1], "wall", emission=emission)  # inward winding emits inward
    b.camera = Camera(eye=(0.1, -0.2, 0.05), target=(1.0, 0.3, 0.2), fov=70, width=size,
                      height=size)
    return b.build()


@check("structs: light_t layout")
def _check_light_layout(rt: Runtime) -> tuple:
    return float(len(layout_mismatches(rt, "lights.h", "light_t", LIGHT_DTYPE))), 0.0


@check("path tracer: closed emitting box, L = Le/(1-a)")
def _check_closed_box(rt: Runtime) -> tuple:
    size, spp, tol = (2, 2, 0.5) if rt.oclgrind else (8, 32, 0.05)
    beauty = render(rt, closed_box_scene(0.5, 0.5, size), spp=spp, seed=1).layers["beauty"]
    return abs(float(np.mean(beauty)) - 1.0), tol
