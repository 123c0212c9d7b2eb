"""``cornell-glossy``: the Cornell box (walls at +-1) with a Phong sphere and a GGX box.

Proportions and light colour after the classic box; the glossy pair gives the caching methods
both a smooth and a sharp-edged glossy receiver next to coloured walls.
"""
from __future__ import annotations

from pyclrender.scene import SceneBuilder, ggx, lambert, phong
from pyclrender.scene.camera import Camera
from pyclrender.scene.model import Scene
from pyclrender.scene.shapes import cube, rectangle, sphere
from pyclrender.scene.transforms import compose, rotate, scale, translate


def build(width: int = 256, height: int = 256, sphere_subdivisions: int = 3) -> Scene:
    """The scene at ``width`` x ``height``; ~1.3k triangles with the default sphere."""
    b = SceneBuilder("cornell-glossy")
    b.add_material(lambert("white", (0.73, 0.73, 0.73)))
    b.add_material(lambert("red", (0.63, 0.065, 0.05)))
    b.add_material(lambert("green", (0.14, 0.45, 0.091)))
    b.add_material(lambert("light-backing", (0.78, 0.78, 0.78)))
    b.add_material(phong("phong-sphere", ks=(0.6, 0.6, 0.6), exponent=120, kd=(0.3, 0.1, 0.1)))
    b.add_material(ggx("ggx-box", reflectance=(0.95, 0.78, 0.45), alpha=0.15))
    walls = {"floor": ((1, 0, 0), -90, (0, -1, 0), "white"),
             "ceiling": ((1, 0, 0), 90, (0, 1, 0), "white"),
             "back": ((0, 1, 0), 0, (0, 0, -1), "white"),
             "left": ((0, 1, 0), 90, (-1, 0, 0), "red"),
             "right": ((0, 1, 0), -90, (1, 0, 0), "green")}
    for name, (axis, angle, offset, mat) in walls.items():
        v, f, n = rectangle()
        b.add_mesh(name, v, f, mat, transform=compose(rotate(axis, angle), translate(offset)))
    v, f, n = rectangle()
    b.add_mesh("light", v, f, "light-backing", emission=(17.0, 12.0, 4.0),
               transform=compose(scale((0.25, 0.2, 1)), rotate((1, 0, 0), 90),
                                 translate((0, 0.99, 0))))
    v, f, n = sphere((-0.42, -0.62, 0.2), 0.38, sphere_subdivisions)
    b.add_mesh("phong-sphere", v, f, "phong-sphere", normals=n)
    v, f, n = cube()
    b.add_mesh("ggx-box", v, f, "ggx-box",
               transform=compose(scale((0.28, 0.6, 0.28)), rotate((0, 1, 0), 22),
                                 translate((0.4, -0.4, -0.35))))
    b.camera = Camera(eye=(0, 0, 3.9), target=(0, 0, 0), up=(0, 1, 0), fov=39.3,
                      width=width, height=height)
    return b.build()
