"""Procedural meshes: Mitsuba's unit rectangle, cube and sphere, and a lathe for revolved shapes.

Each returns (vertices (V, 3), triangles (T, 3), normals (V, 3) or None) in float64/int64,
ready for :meth:`SceneBuilder.add_mesh` (which applies the transform).
"""
from __future__ import annotations

import numpy as np
import trimesh


def rectangle() -> tuple:
    """The square [-1, 1]^2 in the plane z = 0, facing +z (Mitsuba's ``rectangle``)."""
    v = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64)
    return v, np.array([[0, 1, 2], [0, 2, 3]]), None


def cube() -> tuple:
    """The cube [-1, 1]^3 with four vertices per face, so faces stay flat (Mitsuba's ``cube``)."""
    verts, tris = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, w = (axis + 1) % 3, (axis + 2) % 3
            quad = np.zeros((4, 3))
            quad[:, axis] = sign
            quad[:, u] = [-1, 1, 1, -1]
            quad[:, w] = [-1, -1, 1, 1]
            b = 4 * len(verts)
            order = [[0, 1, 2], [0, 2, 3]] if sign > 0 else [[0, 2, 1], [0, 3, 2]]
            tris.extend([[b + i for i in tri] for tri in order])
            verts.append(quad)
    return np.concatenate(verts), np.array(tris), None


def sphere(center=(0.0, 0.0, 0.0), radius: float = 1.0, subdivisions: int = 3) -> tuple:
    """Icosphere (20 * 4**subdivisions triangles) with exact radial shading normals."""
    if radius <= 0:
        raise ValueError(f"sphere radius must be > 0, got {radius}")
    if not 0 <= int(subdivisions) <= 6:
        raise ValueError(f"sphere subdivisions must be in [0, 6], got {subdivisions}")
    ico = trimesh.creation.icosphere(subdivisions=int(subdivisions), radius=1.0)
    unit = np.asarray(ico.vertices, dtype=np.float64)
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    return unit * radius + np.asarray(center, dtype=np.float64), np.asarray(ico.faces), unit


def lathe(profile, segments: int = 32) -> tuple:
    """Revolve a 2-D profile of (radius, height) points about the +y axis.

    Points with radius 0 (on the axis) become a single vertex with a triangle fan, so poles make
    no degenerate triangles. Shading normals follow the profile's tangent, so revolved pieces look
    smooth with few segments.
    """
    p = np.asarray(profile, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise ValueError(f"lathe profile must be at least two (radius, height) points, "
                         f"got shape {p.shape}")
    if np.any(p[:, 0] < 0) or not np.all(np.isfinite(p)):
        raise ValueError("lathe profile radii must be finite and >= 0")
    if segments < 3:
        raise ValueError(f"lathe segments must be >= 3, got {segments}")
    tangent = np.gradient(p, axis=0)
    n2 = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)  # outward for a profile going up
    n2 /= np.maximum(np.linalg.norm(n2, axis=1, keepdims=True), 1e-300)
    phi = 2 * np.pi * np.arange(segments) / segments
    c, s = np.cos(phi), np.sin(phi)
    verts, norms, rings = [], [], []
    for (r, y), (nr, ny) in zip(p, n2):
        start = len(verts)
        if r == 0:
            verts.append([0.0, y, 0.0])
            norms.append([0.0, np.sign(ny) or 1.0, 0.0])
            rings.append([start] * segments)
        else:
            verts.extend(np.stack([r * c, np.full(segments, y), r * s], axis=1))
            norms.extend(np.stack([nr * c, np.full(segments, ny), nr * s], axis=1))
            rings.append(list(range(start, start + segments)))
    tris = []
    for a, b in zip(rings[:-1], rings[1:]):
        for k in range(segments):
            k1 = (k + 1) % segments
            if a[k] != a[k1]:  # wound outwards for a profile that rises
                tris.append([a[k], b[k], a[k1]])
            if b[k] != b[k1]:
                tris.append([a[k1], b[k], b[k1]])
    return np.array(verts), np.array(tris), np.array(norms)
