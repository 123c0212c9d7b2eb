"""``cornell-animated``: a Cornell box where a diffuse box and a glossy sphere cross the floor
while the camera dollies in (frames 0..23 at 24 fps).

The animated scene of animation relighting (``pyclrender precompute-animation``): every surface is
wound to face into the box (gathers face their winding normal); the glossy sphere's diffuse and
specular colours are both grey, so its BRDF factors into a colour times a scalar exactly. The
ceiling light is there for ``pyclrender render --frame T``; animation relighting ignores it and
takes its lights at run time.
"""
from __future__ import annotations

import dataclasses

from pyclrender.scene import SceneBuilder, lambert, phong
from pyclrender.scene.animation import Animation, Keyframe, Track, quaternion
from pyclrender.scene.camera import Camera
from pyclrender.scene.model import Scene
from pyclrender.scene.shapes import cube, rectangle, sphere
from pyclrender.scene.transforms import compose, rotate, scale, translate


def build(width: int = 160, height: int = 90, frames: int = 24,
          sphere_subdivisions: int = 3) -> Scene:
    """The scene at ``width`` x ``height`` with ``frames`` frames (>= 2); ~1.3k triangles."""
    if int(frames) < 2:
        raise ValueError(f"cornell-animated needs frames >= 2, got {frames}")
    last = int(frames) - 1
    b = SceneBuilder("cornell-animated")
    b.add_material(lambert("white", (0.73, 0.73, 0.73)))
    b.add_material(lambert("red", (0.63, 0.065, 0.05)))
    b.add_material(lambert("green", (0.14, 0.45, 0.091)))
    b.add_material(lambert("light-backing", (0.78, 0.78, 0.78)))
    b.add_material(lambert("diffuse-box", (0.75, 0.7, 0.45)))
    b.add_material(phong("glossy-sphere", ks=(0.45, 0.45, 0.45), exponent=40,
                         kd=(0.3, 0.3, 0.3)))
    walls = {"floor": ((1, 0, 0), -90, (0, -1, 0), "white"),
             "ceiling": ((1, 0, 0), 90, (0, 1, 0), "white"),
             "back": ((0, 1, 0), 0, (0, 0, -1), "white"),
             "left": ((0, 1, 0), 90, (-1, 0, 0), "red"),
             "right": ((0, 1, 0), -90, (1, 0, 0), "green")}
    for name, (axis, angle, offset, mat) in walls.items():
        v, f, _ = rectangle()
        b.add_mesh(name, v, f, mat, transform=compose(rotate(axis, angle), translate(offset)))
    v, f, _ = rectangle()
    b.add_mesh("light", v, f, "light-backing", emission=(17.0, 12.0, 4.0),
               transform=compose(scale((0.25, 0.2, 1)), rotate((1, 0, 0), 90),
                                 translate((0, 0.99, 0))))
    v, f, _ = cube()
    b.add_mesh("diffuse-box", v, f, "diffuse-box",
               transform=compose(scale((0.22, 0.3, 0.22)), translate((-0.55, -0.7, -0.3))))
    v, f, n = sphere((0.45, -0.72, 0.35), 0.28, sphere_subdivisions)
    b.add_mesh("glossy-sphere", v, f, "glossy-sphere", normals=n)
    b.camera = Camera(eye=(0, 0, 3.9), target=(0, 0, 0), up=(0, 1, 0), fov=39.3,
                      width=width, height=height)
    scene = b.build()
    # The box slides right along the back and turns a quarter revolution about its own axis;
    # the sphere rolls left along the front (their paths never meet); the camera dollies in by 0.6.
    box = Track((Keyframe(0.0),
                 Keyframe(last / 2, (0.45, 0.0, 0.0), tuple(quaternion((0, 1, 0), 45))),
                 Keyframe(float(last), (0.9, 0.0, 0.0), tuple(quaternion((0, 1, 0), 90)))),
                pivot=(-0.55, -0.7, -0.3))
    ball = Track((Keyframe(0.0), Keyframe(float(last), (-0.9, 0.0, 0.0),
                                          tuple(quaternion((0, 0, 1), 180)))),
                 pivot=(0.45, -0.72, 0.35))
    cam = Track((Keyframe(0.0), Keyframe(float(last), (0.0, 0.0, -0.6))))
    return dataclasses.replace(scene, animation=Animation(
        0, last, 24.0, {"diffuse-box": box, "glossy-sphere": ball}, cam))
