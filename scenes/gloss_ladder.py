"""``gloss-ladder``: two rows of spheres stepping through gloss under one area light.

Front row: normalised Phong with exponents 10, 30, 100, 300, 1000; back row: isotropic Ward with
alphas 0.3, 0.1, 0.05, 0.02; from wide to sharp, the range over which radiance caching with
spherical harmonics stops working and the directional cache must take over.
"""
from __future__ import annotations

from pyclrender.scene import SceneBuilder, lambert, phong, ward
from pyclrender.scene.camera import Camera
from pyclrender.scene.model import Scene
from pyclrender.scene.shapes import rectangle, sphere
from pyclrender.scene.transforms import compose, rotate, scale, translate

PHONG_EXPONENTS = (10, 30, 100, 300, 1000)
WARD_ALPHAS = (0.3, 0.1, 0.05, 0.02)


def build(width: int = 384, height: int = 192, sphere_subdivisions: int = 3) -> Scene:
    """The scene at ``width`` x ``height``; ~11.6k triangles with the default spheres."""
    b = SceneBuilder("gloss-ladder")
    b.add_material(lambert("floor", (0.5, 0.5, 0.5)))
    b.add_material(lambert("backdrop", (0.6, 0.45, 0.3)))
    b.add_material(lambert("light-backing", (0.8, 0.8, 0.8)))
    v, f, _ = rectangle()
    b.add_mesh("floor", v, f, "floor", transform=compose(scale(4), rotate((1, 0, 0), -90)))
    b.add_mesh("backdrop", v, f, "backdrop",
               transform=compose(scale((4, 2, 1)), translate((0, 2, -1.5))))
    b.add_mesh("light", v, f, "light-backing", emission=(10.0, 10.0, 10.0),
               transform=compose(scale((1.5, 0.4, 1)), rotate((1, 0, 0), 90),
                                 translate((0, 2.6, 0.3))))
    rows = [("phong", 0.45, PHONG_EXPONENTS), ("ward", -0.45, WARD_ALPHAS)]
    for lobe, z, values in rows:
        for i, value in enumerate(values):
            x = (i - (len(values) - 1) / 2) * 0.75
            name = f"{lobe}-{value:g}"
            if lobe == "phong":
                b.add_material(phong(name, ks=(0.7, 0.7, 0.7), exponent=value,
                                     kd=(0.2, 0.12, 0.08)))
            else:
                b.add_material(ward(name, rho_s=(0.5, 0.5, 0.5), alpha=value,
                                    kd=(0.08, 0.12, 0.2)))
            v, f, n = sphere((x, 0.3, z), 0.3, sphere_subdivisions)
            b.add_mesh(name, v, f, name, normals=n)
    b.camera = Camera(eye=(0, 1.5, 3.8), target=(0, 0.25, 0), up=(0, 1, 0), fov=32,
                      width=width, height=height)
    return b.build()
