"""A triangle mesh prepared for PRT: positions, triangles and consistently outward vertex normals.

Transfer depends on which side of the surface a vertex sees, so the normals must point out of the
object whatever the file's winding (the shared horse has its winding inverted, so trimesh's vertex
normals point inwards there). Normals are the area-weighted sums of the face normals of the file's
winding, flipped all together when the mesh's signed volume is negative: for a closed mesh (or one
with small holes, like the Stanford bunny) with consistent winding that makes them point outwards.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class PRTMesh:
    """Vertices (V, 3) float32, triangles (T, 3) int32, unit outward normals (V, 3) float32."""

    vertices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray
    source: str = ""

    @property
    def n_vertices(self) -> int:
        return int(len(self.vertices))

    def digest(self) -> str:
        """SHA-256 of positions and triangles: what a stored transfer was computed for."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.vertices, np.float32).tobytes())
        h.update(np.ascontiguousarray(self.triangles, np.int32).tobytes())
        return h.hexdigest()

    def scale(self) -> float:
        """Diagonal of the bounding box (the ray offset is a fraction of it)."""
        if not len(self.vertices):
            return 0.0
        return float(np.linalg.norm(self.vertices.max(axis=0) - self.vertices.min(axis=0)))


def signed_volume(vertices: np.ndarray, triangles: np.ndarray) -> float:
    """Volume enclosed by the winding (divergence theorem); negative for inverted winding."""
    v = np.asarray(vertices, np.float64)[np.asarray(triangles, np.int64)]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


def outward_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit area-weighted vertex normals, oriented by the sign of the signed volume.

    Vertices in no triangle (or only degenerate ones) get (0, 0, 1): they are never seen.
    """
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    w = v[t]
    face = np.cross(w[:, 1] - w[:, 0], w[:, 2] - w[:, 0])  # length = twice the area
    acc = np.zeros_like(v)
    for k in range(3):
        np.add.at(acc, t[:, k], face)
    if signed_volume(v, t) < 0:
        acc = -acc
    length = np.linalg.norm(acc, axis=1)
    out = np.zeros_like(acc)
    good = length > 0
    out[good] = acc[good] / length[good, None]
    out[~good] = (0.0, 0.0, 1.0)
    return out


def prt_mesh(vertices, triangles, normals=None, source: str = "") -> PRTMesh:
    """Validate an indexed mesh and give it outward normals (computed unless ``normals`` given)."""
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise ValueError(f"vertices must have shape (V, 3) with V >= 1, got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"vertices of {source or 'the mesh'} hold NaN or Inf")
    if t.ndim != 2 or t.shape[1] != 3 or len(t) == 0 or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"triangles must be integers of shape (T, 3) with T >= 1, "
                         f"got {t.dtype} {t.shape}")
    if t.min() < 0 or t.max() >= len(v):
        raise ValueError(f"triangles index vertices outside 0..{len(v) - 1}")
    if normals is None:
        n = outward_normals(v, t)
    else:
        n = np.asarray(normals, dtype=np.float64)
        if n.shape != v.shape:
            raise ValueError(f"normals must have shape {v.shape}, got {n.shape}")
        length = np.linalg.norm(n, axis=1, keepdims=True)
        if not np.all(length > 0):
            raise ValueError("normals hold zero vectors")
        redo = np.abs(length - 1.0) > 1e-6  # unit rows stay bit-exact through a save and load
        n = np.where(redo, n / length, n)
    return PRTMesh(np.ascontiguousarray(v, np.float32), np.ascontiguousarray(t, np.int32),
                   np.ascontiguousarray(n, np.float32), source)


def load_prt_mesh(path) -> PRTMesh:
    """Read a mesh file for PRT by the scenes' loader (:func:`pyclrender.scene.meshes.
    load_mesh_file`: trimesh, unprocessed, so vertex order is the file's); its normals are ours."""
    from ..scene.meshes import load_mesh_file

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"mesh file {path} not found")
    vertices, triangles, _ = load_mesh_file(path, face_normals=True)
    return prt_mesh(vertices, triangles, source=str(path))
