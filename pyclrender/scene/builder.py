"""Assemble a :class:`Scene` shape by shape, validating each piece as it comes.

Every loader (own format, Mitsuba XML, built-in scenes) goes through :class:`SceneBuilder`, so the
checks live in one place: finite vertices, indices in range, zero-area triangles dropped with a
warning, zero-area lights refused, materials referenced by name.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Optional

import numpy as np
import trimesh

from .camera import Camera
from .emitters import Emitter, area_light
from .errors import SceneError
from .materials import Material
from .model import Scene, ShapeInfo
from .transforms import apply_normals, apply_points

# A triangle is degenerate when its area is below this fraction of the squared bounding-box
# diagonal of its mesh: float32 vertices cannot resolve a smaller one.
_DEGENERATE_REL_AREA = 1e-14


@dataclass
class _Shape:
    name: str
    source: str
    vertices: np.ndarray
    triangles: np.ndarray
    normals: Optional[np.ndarray]
    material: int
    emission: Optional[tuple]
    signed_volume: float
    sphere: Optional[tuple] = None   # (centre, radius) of a sphere light, world space


def signed_volume(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """Signed volume of a closed mesh (negative when wound inwards); NaN if it is not closed."""
    mesh = trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(triangles), process=True)
    if len(mesh.faces) == 0 or not mesh.is_watertight:
        return float("nan")
    return float(mesh.volume)


class SceneBuilder:
    """Collects materials, shapes, emitters and the camera; :meth:`build` makes the Scene."""

    def __init__(self, name: str = "scene"):
        self.name = name
        self._materials: list = []
        self._shapes: list = []
        self._emitters: list = []
        self.camera: Optional[Camera] = None
        self.spp: Optional[int] = None          # what the file asks a renderer for, if anything
        self.max_depth: Optional[int] = None

    def add_material(self, material: Material) -> int:
        """Add ``material`` to the table; its name must be new. Returns its index."""
        if any(m.name == material.name for m in self._materials):
            raise SceneError(f"material {material.name!r} is defined twice")
        self._materials.append(material)
        return len(self._materials) - 1

    def has_material(self, name: str) -> bool:
        return any(m.name == name for m in self._materials)

    def material_index(self, name: str, source=None) -> int:
        for i, m in enumerate(self._materials):
            if m.name == name:
                return i
        known = ", ".join(repr(m.name) for m in self._materials) or "none defined"
        raise SceneError(f"{source or self.name}: unknown material {name!r} (known: {known})")

    def add_emitter(self, emitter: Emitter) -> None:
        """Add a point, spot or environment light (area lights come with their shape)."""
        if emitter.kind == "area":
            raise SceneError("area emitters are attached to a shape: use add_mesh(emission=...)")
        self._emitters.append(emitter)

    def add_mesh(self, name: str, vertices, triangles, material: str, *, transform=None,
                 normals=None, emission=None, source: str = "",
                 sphere: Optional[tuple] = None) -> Optional[int]:
        """Add a triangle mesh (world space after ``transform``, a 4x4 matrix).

        Parameters
        ----------
        name : str
            Shape name (for messages and :class:`ShapeInfo`).
        vertices : array-like of shape (V, 3)
        triangles : array-like of shape (T, 3), integer
        material : str
            Name of a material added before.
        normals : array-like of shape (V, 3), optional
            Shading normals; zero rows mean "use the geometric normal".
        emission : rgb, optional
            Makes the shape an area light of this radiance.
        source : str
            File the mesh came from, named in messages.
        sphere : (centre, radius), optional
            World-space sphere that an emitting mesh is inscribed in (lights sample its cone).

        Returns the shape's index, or None when every triangle was degenerate (and dropped).
        """
        label = source or name
        mat = self.material_index(material, label)
        v = np.asarray(vertices, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise SceneError(f"{label}: vertices must have shape (V, 3), got {v.shape}")
        bad = ~np.all(np.isfinite(v), axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise SceneError(f"{label}: vertices: {int(bad.sum())} vertices are NaN or Inf "
                             f"(first: vertex {i} = {v[i].tolist()})")
        t = np.asarray(triangles)
        if t.ndim != 2 or t.shape[1] != 3 or (t.size and not np.issubdtype(t.dtype, np.integer)):
            raise SceneError(f"{label}: triangles must be integers of shape (T, 3), "
                             f"got {t.dtype} {t.shape}")
        if len(t) == 0:
            raise SceneError(f"{label}: triangles: the mesh has no triangles")
        if t.min() < 0 or t.max() >= len(v):
            raise SceneError(f"{label}: triangles: vertex index out of range [0, {len(v)}) "
                             f"(min {t.min()}, max {t.max()})")
        n = None
        if normals is not None:
            n = np.asarray(normals, dtype=np.float64)
            if n.shape != v.shape or not np.all(np.isfinite(n)):
                raise SceneError(f"{label}: normals must be finite with shape {v.shape}, "
                                 f"got {n.shape}")
        if transform is not None:
            m = np.asarray(transform, dtype=np.float64)
            v = apply_points(m, v)
            if n is not None:
                n = apply_normals(m, n)
        elif n is not None:  # rows already unit stay bit-exact, so a saved scene reloads the same
            length = np.linalg.norm(n, axis=1, keepdims=True)
            redo = (length > 0) & (np.abs(length - 1) > 1e-6)
            n = np.divide(n, length, out=n.copy(), where=redo)
        if not np.all(np.isfinite(v)) or np.abs(v).max() > 1e30:
            raise SceneError(f"{label}: vertices: not finite in float32 after the transform")
        v32 = v.astype(np.float32)
        w = v32.astype(np.float64)[t]
        area = 0.5 * np.linalg.norm(np.cross(w[:, 1] - w[:, 0], w[:, 2] - w[:, 0]), axis=1)
        diag2 = float(np.sum((v32.max(axis=0) - v32.min(axis=0)).astype(np.float64) ** 2))
        keep = area > max(_DEGENERATE_REL_AREA * diag2, 0.0)
        if emission is not None and not keep.any():
            raise SceneError(f"{label}: emission: the area light has zero area "
                             f"({len(t)} triangles, all degenerate)")
        if not keep.all():
            warnings.warn(f"{label}: dropped {int((~keep).sum())} degenerate (zero-area) "
                          f"triangles of {len(t)}", stacklevel=2)
            if not keep.any():
                return None
            t = t[keep]
        rgb = None if emission is None else area_light(emission).radiance
        self._shapes.append(_Shape(name, source or name, v32, t.astype(np.int32),
                                   None if n is None else n.astype(np.float32), mat, rgb,
                                   signed_volume(v32, t),
                                   sphere if emission is not None else None))
        return len(self._shapes) - 1

    def build(self) -> Scene:
        """The Scene; area lights take the first emitter indices, in shape order."""
        if self.camera is None:
            raise SceneError(f"{self.name}: camera: the scene defines no camera")
        if not self._shapes:
            raise SceneError(f"{self.name}: shapes: the scene has no shapes")
        verts, tris, tmat, temit, norms, infos, emitters = [], [], [], [], [], [], []
        any_normals = any(s.normals is not None for s in self._shapes)
        v0 = t0 = 0
        for s in self._shapes:
            e = -1
            if s.emission is not None:
                e = len(emitters)
                emitters.append(area_light(s.emission, *(s.sphere or ((0, 0, 0), 0.0))))
            verts.append(s.vertices)
            tris.append(s.triangles + v0)
            tmat.append(np.full(len(s.triangles), s.material, np.int32))
            temit.append(np.full(len(s.triangles), e, np.int32))
            if any_normals:
                norms.append(s.normals if s.normals is not None
                             else np.zeros_like(s.vertices))
            infos.append(ShapeInfo(s.name, s.source, v0, len(s.vertices), t0, len(s.triangles),
                                   s.material, e, s.signed_volume))
            v0 += len(s.vertices)
            t0 += len(s.triangles)
        emitters.extend(self._emitters)
        return Scene(vertices=np.concatenate(verts), triangles=np.concatenate(tris),
                     triangle_material=np.concatenate(tmat),
                     triangle_emitter=np.concatenate(temit),
                     materials=list(self._materials), emitters=emitters, camera=self.camera,
                     normals=np.concatenate(norms) if any_normals else None,
                     shapes=tuple(infos), name=self.name, spp=self.spp,
                     max_depth=self.max_depth)
