"""``turntable``: a scanned mesh turns on a glossy platter by a red wall that bleeds onto it.

Frames 0..23 at 24 fps.

The second animated scene of animation relighting (``pyclrender precompute-animation``): an open
box (white floor, ceiling, back and right walls, a saturated red left wall), a grey glossy platter
on the floor, and on it a white diffuse mesh turning a full revolution about the vertical axis,
15 degrees a frame (quaternion keyframes every 90 degrees, slerped between). The mesh's side
towards the red wall takes its colour by one diffuse bounce; its far side sees white walls.

The mesh is the Cyberware horse of ``../shared/data/meshes/horse.ply`` (beside the project root:
looked up from the working directory, then from the source tree), stood up (the file is z-up and
wound inwards: both corrected), scaled to a length of 1 and cut to about 6,500 triangles by vertex
clustering (:mod:`pyclrender.scene.decimate`). Where that file is absent the scene is built from
the trefoil knot that ships with the package (``scenes/trefoil.ply``) instead, so ``turntable``
always exists; ``mesh="horse"`` or ``mesh="trefoil"`` (Python: ``load_scene("turntable",
mesh=...)``) asks for one of them, and the mesh's shape records the file it came from. Every
surface is wound to face the room (gathers face their winding normal). The ceiling light is for
``pyclrender render --frame T``; animation relighting takes its lights at run time.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Optional

import numpy as np
import trimesh

from pyclrender.scene import SceneBuilder, SceneError, lambert, phong
from pyclrender.scene.animation import Animation, Keyframe, Track, quaternion
from pyclrender.scene.camera import Camera
from pyclrender.scene.decimate import cluster_vertices
from pyclrender.scene.meshes import load_mesh_file
from pyclrender.scene.model import Scene
from pyclrender.scene.shapes import lathe, rectangle
from pyclrender.scene.transforms import compose, rotate, scale, translate

CENTRE = (-0.35, -1.0, 0.0)      # the turntable's axis meets the floor here (red wall at x = -1)
PLATTER = (0.55, 0.04)           # radius, height
LENGTH = 1.0                     # the mesh's longest side after scaling
HORSE_CELLS = 48                 # vertex-clustering grid: ~6.5k of the horse's 97k triangles
DEGREES_PER_FRAME = 15.0


def shared_mesh(name: str) -> Optional[Path]:
    """``../shared/data/meshes/NAME`` beside the project root (from the working directory, then
    from the source tree of an editable install), or None."""
    here = Path(__file__).resolve().parents[1]
    for root in (Path.cwd(), here):
        path = root / ".." / "shared" / "data" / "meshes" / name
        if path.is_file():
            return path.resolve()
    return None


def _packaged_trefoil() -> Path:
    return Path(__file__).resolve().parent / "trefoil.ply"


def turntable_mesh(mesh: str = "auto") -> tuple:
    """(vertices, triangles, source path, up-axis rotation) of the turning mesh at rest, before
    scaling: the shared horse, or the packaged trefoil knot."""
    if mesh not in ("auto", "horse", "trefoil"):
        raise SceneError(f"turntable: mesh: one of auto, horse, trefoil, got {mesh!r}")
    horse = shared_mesh("horse.ply") if mesh in ("auto", "horse") else None
    if mesh == "horse" and horse is None:
        raise SceneError("turntable: mesh: horse asked for, but ../shared/data/meshes/horse.ply "
                         "is not beside the project root (use mesh='trefoil')")
    if horse is not None:
        v, t, _ = load_mesh_file(horse, face_normals=True)
        if trimesh.Trimesh(v, t, process=False).volume < 0:   # the horse is wound inwards
            t = t[:, ::-1]
        v, t = cluster_vertices(v, t, HORSE_CELLS)
        # z-up, its length along y: stand it up (z -> y) and turn it side-on (length along x)
        up = compose(rotate((1, 0, 0), -90), rotate((0, 1, 0), 90))
        return v, t, horse, up
    path = _packaged_trefoil()
    v, t, _ = load_mesh_file(path, face_normals=True)
    return v, t, path, np.eye(4)       # the knot lies in the xy plane: it faces the camera


def build(width: int = 160, height: int = 90, frames: int = 24, mesh: str = "auto") -> Scene:
    """The scene at ``width`` x ``height`` with ``frames`` frames (>= 2)."""
    if int(frames) < 2:
        raise ValueError(f"turntable needs frames >= 2, got {frames}")
    last = int(frames) - 1
    b = SceneBuilder("turntable")
    b.add_material(lambert("white", (0.75, 0.75, 0.75)))
    b.add_material(lambert("red", (0.8, 0.08, 0.05)))
    b.add_material(lambert("light-backing", (0.78, 0.78, 0.78)))
    b.add_material(lambert("mesh", (0.8, 0.8, 0.8)))
    b.add_material(phong("platter", ks=(0.4, 0.4, 0.4), exponent=30, kd=(0.35, 0.35, 0.35)))
    walls = {"floor": ((1, 0, 0), -90, (0, -1, 0), "white"),
             "ceiling": ((1, 0, 0), 90, (0, 1, 0), "white"),
             "back": ((0, 1, 0), 0, (0, 0, -1), "white"),
             "left": ((0, 1, 0), 90, (-1, 0, 0), "red"),
             "right": ((0, 1, 0), -90, (1, 0, 0), "white")}
    for name, (axis, angle, offset, mat) in walls.items():
        v, f, _ = rectangle()
        b.add_mesh(name, v, f, mat, transform=compose(rotate(axis, angle), translate(offset)))
    v, f, _ = rectangle()
    b.add_mesh("light", v, f, "light-backing", emission=(12.0, 12.0, 12.0),
               transform=compose(scale((0.3, 0.3, 1)), rotate((1, 0, 0), 90),
                                 translate((-0.2, 0.99, 0))))
    r, h = PLATTER
    v, f, _ = lathe([(0.0, 0.0), (r, 0.0), (r, h), (0.0, h)], segments=48)
    b.add_mesh("platter", v, f, "platter", transform=translate(CENTRE))   # geometric normals
    v, f, source, up = turntable_mesh(mesh)
    v = (np.c_[v, np.ones(len(v))] @ up.T)[:, :3]
    lo, hi = v.min(axis=0), v.max(axis=0)
    s = LENGTH / float((hi - lo).max())
    base = np.array([(lo[0] + hi[0]) / 2, lo[1], (lo[2] + hi[2]) / 2])
    v = (v - base) * s + np.asarray(CENTRE) + (0.0, h, 0.0)   # standing on the platter
    normals = trimesh.Trimesh(v, f, process=False).vertex_normals   # smooth, from the winding
    b.add_mesh("mesh", v, f, "mesh", normals=normals, source=str(source))
    b.camera = Camera(eye=(0, 0, 3.9), target=(0, 0, 0), up=(0, 1, 0), fov=39.3,
                      width=width, height=height)
    scene = b.build()
    # a full revolution, keyed every 90 degrees: slerp between keys turns at a constant rate
    step = 90.0 / DEGREES_PER_FRAME
    n_keys = int(np.ceil(last / step)) + 1
    keys = tuple(Keyframe(k * step, rotate=tuple(quaternion((0, 1, 0), 90.0 * k)))
                 for k in range(n_keys))
    turn = Track(keys, pivot=CENTRE)
    return dataclasses.replace(scene, animation=Animation(0, last, 24.0, {"mesh": turn}))
