"""The scene as flat numpy arrays: what every later stage (BVH, integrators, PRT) reads.

Triangles of all shapes share one vertex array; each shape keeps one material, and an emissive
shape's triangles name its area light in ``triangle_emitter``. Winding is not trusted for anything
(the renderer orients normals against the incoming ray), but each shape records its signed volume
so an inverted closed mesh is visible.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .camera import Camera
from .materials import material_table


@dataclass(frozen=True)
class ShapeInfo:
    """Where one shape lives in the flat arrays, and what it was made from.

    ``signed_volume`` is NaN for a mesh that is not closed (the number would mean nothing);
    ``inverted`` is True when a closed mesh's volume is negative (its winding points inwards).
    """

    name: str
    source: str
    vertex_start: int
    vertex_count: int
    triangle_start: int
    triangle_count: int
    material: int
    emitter: int
    signed_volume: float

    @property
    def inverted(self) -> bool:
        return bool(self.signed_volume < 0)

    @property
    def triangles(self) -> slice:
        return slice(self.triangle_start, self.triangle_start + self.triangle_count)

    @property
    def vertices(self) -> slice:
        return slice(self.vertex_start, self.vertex_start + self.vertex_count)


@dataclass(eq=False)  # arrays do not compare to one bool; compare fields explicitly
class Scene:
    """A renderable scene. Build one with :class:`SceneBuilder` or :func:`load_scene`.

    Attributes
    ----------
    vertices : ndarray of shape (V, 3), float32
    triangles : ndarray of shape (T, 3), int32
        Vertex indices; winding is arbitrary.
    triangle_material : ndarray of shape (T,), int32
        Index into ``materials``.
    triangle_emitter : ndarray of shape (T,), int32
        Index into ``emitters`` of the area light a triangle belongs to, or -1.
    materials : list of Material
    emitters : list of Emitter
        Area lights first (in shape order), then point, spot and environment lights.
    camera : Camera
    normals : ndarray of shape (V, 3), float32, or None
        Shading normals; a zero row means "use the geometric normal".
    shapes : list of ShapeInfo
    name : str
    spp, max_depth : int or None
        What the scene file asks a renderer for (Mitsuba's sampler ``sample_count`` and the
        integrator's depth, in bounces after the camera hit), when it says.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    triangle_material: np.ndarray
    triangle_emitter: np.ndarray
    materials: list
    emitters: list
    camera: Camera
    normals: Optional[np.ndarray] = None
    shapes: tuple = ()
    name: str = "scene"
    animation: Optional[object] = None
    spp: Optional[int] = None
    max_depth: Optional[int] = None

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    def material_index(self, name: str) -> int:
        """Table index of the material called ``name``."""
        for i, m in enumerate(self.materials):
            if m.name == name:
                return i
        raise KeyError(f"no material named {name!r} in scene {self.name!r}")

    def material_records(self) -> np.ndarray:
        """The material table as the device's structured dtype."""
        return material_table(self.materials)

    def triangle_areas(self) -> np.ndarray:
        """Area of each triangle (T,), float64."""
        v = self.vertices.astype(np.float64)[self.triangles]
        return 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)

    def emitter_triangles(self, index: int) -> np.ndarray:
        """Indices of the triangles of area light ``index`` (empty for other kinds)."""
        return np.flatnonzero(self.triangle_emitter == index).astype(np.int32)

    def emitter_area(self, index: int) -> float:
        """Total area of area light ``index``."""
        return float(self.triangle_areas()[self.emitter_triangles(index)].sum())

    def emitter_power(self, index: int) -> float:
        """Power (mean over rgb, W) of an area, point or spot light; an upper bound for spots."""
        e = self.emitters[index]
        if e.kind == "area":  # one-sided Lambertian emitter: pi * L * A
            return float(np.pi * np.mean(e.radiance) * self.emitter_area(index))
        return e.intensity_power()

    def bounds(self) -> tuple:
        """(lower, upper) corners (3,) float32 of the triangles' vertices."""
        if self.n_triangles == 0:
            raise ValueError(f"scene {self.name!r} has no triangles, so no bounds")
        used = self.vertices[np.unique(self.triangles)]
        return used.min(axis=0), used.max(axis=0)

    def summary(self) -> dict:
        """Counts for a one-screen summary (and ``--json``)."""
        kinds = {}
        for e in self.emitters:
            kinds[e.kind] = kinds.get(e.kind, 0) + 1
        return {"name": self.name, "triangles": int(self.n_triangles),
                "vertices": int(len(self.vertices)), "shapes": len(self.shapes),
                "materials": len(self.materials), "emitters": len(self.emitters),
                "emitter_kinds": kinds,
                "emissive_triangles": int((self.triangle_emitter >= 0).sum()),
                "inverted_shapes": [s.name for s in self.shapes if s.inverted],
                "resolution": [self.camera.width, self.camera.height]}

    def with_resolution(self, width: int, height: int) -> "Scene":
        """A shallow copy whose camera renders at ``width`` x ``height``."""
        return Scene(self.vertices, self.triangles, self.triangle_material,
                     self.triangle_emitter, self.materials, self.emitters,
                     self.camera.with_resolution(width, height), self.normals, self.shapes,
                     self.name, self.animation, self.spp, self.max_depth)

    def at_frame(self, t: float) -> "Scene":
        """The static scene of frame ``t``: animated shapes moved from their rest pose, the
        camera moved by its track. A scene without animation has only frame 0."""
        from .animation import Animation
        from .transforms import apply_normals, apply_points

        anim = self.animation if self.animation is not None else Animation()
        anim.check_frame(t, f"scene {self.name!r}: frame")
        verts = self.vertices
        normals = self.normals
        if anim.shapes:
            verts = verts.copy()
            normals = None if normals is None else normals.copy()
            for s in self.shapes:
                track = anim.shapes.get(s.name)
                if track is None:
                    continue
                m = track.matrix(t)
                verts[s.vertices] = apply_points(m, self.vertices[s.vertices]).astype(np.float32)
                if normals is not None:
                    normals[s.vertices] = apply_normals(m, self.normals[s.vertices])
        cam = self.camera
        if anim.camera is not None:
            m = anim.camera.matrix(t)
            eye, target = apply_points(m, np.array([cam.eye, cam.target]))
            up = m[:3, :3] @ np.asarray(cam.up)
            cam = Camera(tuple(eye), tuple(target), tuple(up), cam.fov, cam.width, cam.height)
        return Scene(verts, self.triangles, self.triangle_material, self.triangle_emitter,
                     self.materials, self.emitters, cam, normals, self.shapes,
                     f"{self.name}", None, self.spp, self.max_depth)
