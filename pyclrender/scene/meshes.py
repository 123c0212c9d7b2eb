"""Triangle meshes from files through trimesh (OBJ, PLY, GLB/GLTF, STL), validated.

Meshes are read with ``process=False``: trimesh's processing would silently merge vertices and
drop NaN ones, hiding exactly what the scene checks must report.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import trimesh

from .errors import SceneError

FORMATS = ("obj", "ply", "glb", "gltf", "stl")


def load_mesh_file(path, face_normals: bool = False) -> tuple:
    """(vertices (V, 3) float64, triangles (T, 3) int64, normals (V, 3) or None) of a file.

    Multi-mesh files (GLTF scenes, OBJ groups) are flattened with their node transforms.
    Without ``face_normals`` the file's vertex normals are used, or smooth ones computed
    (Mitsuba's rule); with it there are none and the renderer uses geometric normals.
    NaN/Inf vertices are left in place for :class:`SceneBuilder` to report.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{path}: filename: mesh file not found")
    ext = path.suffix.lower().lstrip(".")
    if ext not in FORMATS:
        raise SceneError(f"{path}: filename: unsupported mesh format {ext!r} (one of {FORMATS})")
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except ImportError:
        # trimesh reaches for an optional decoder (charset_normalizer) when a text format is not
        # UTF-8: that is a broken file, not a missing dependency of ours
        raise SceneError(f"{path}: unreadable mesh (not valid {ext.upper()} text)") from None
    except Exception as exc:  # trimesh raises many types for a bad file
        raise SceneError(f"{path}: unreadable mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneError(f"{path}: triangles: the file holds no triangles")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    triangles = np.asarray(mesh.faces, dtype=np.int64)
    if triangles.min() < 0 or triangles.max() >= len(vertices):
        raise SceneError(f"{path}: triangles: vertex indices outside 0..{len(vertices) - 1} "
                         f"(up to {int(triangles.max())})")
    normals: Optional[np.ndarray] = None
    if not face_normals and np.all(np.isfinite(vertices)):
        with np.errstate(invalid="ignore", divide="ignore"):
            n = np.asarray(mesh.vertex_normals, dtype=np.float64)
        if n.shape == vertices.shape:
            normals = np.where(np.isfinite(n), n, 0.0)
    return vertices, triangles, normals
