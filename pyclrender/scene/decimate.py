"""Mesh decimation by vertex clustering (Rossignac and Borrel 1993), for built-in scenes that
need a scanned mesh at a few thousand triangles.

The mesh's bounding box is cut into a grid of cubic cells; all vertices in a cell merge into their
mean, triangles whose corners fall into fewer than three cells vanish, and duplicates are dropped.
It is deterministic (no random seeds, no iteration order), keeps each surviving triangle's winding,
and is vectorised. Quadric simplification keeps shape better, but needs a compiled extra
(``fast_simplification``) for what is, here, a stand-in at thumbnail resolution.
"""
from __future__ import annotations

import numpy as np


def cluster_vertices(vertices, triangles, cells: int) -> tuple:
    """(vertices (V', 3) float64, triangles (T', 3) int64) with ``cells`` cells along the box's
    longest side."""
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles, dtype=np.int64)
    if int(cells) < 1:
        raise ValueError(f"cluster_vertices: cells must be >= 1, got {cells}")
    lo, hi = v.min(axis=0), v.max(axis=0)
    size = float((hi - lo).max()) / int(cells)
    if not size > 0:
        raise ValueError("cluster_vertices: the mesh has no extent")
    ijk = np.minimum(((v - lo) / size).astype(np.int64), int(cells) - 1)
    used = np.zeros(len(v), bool)
    used[t.ravel()] = True                      # unreferenced vertices do not pull the means
    key = (ijk[:, 0] * (cells + 1) + ijk[:, 1]) * (cells + 1) + ijk[:, 2]
    key = np.where(used, key, -1)
    uniq, inverse = np.unique(key, return_inverse=True)
    counts = np.bincount(inverse, minlength=len(uniq)).astype(np.float64)
    mean = np.stack([np.bincount(inverse, weights=v[:, k], minlength=len(uniq))
                     for k in range(3)], axis=1) / counts[:, None]
    tri = inverse[t]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    tri = tri[keep]
    # the same three clusters in any order is the same triangle: keep its first occurrence
    _, first = np.unique(np.sort(tri, axis=1), axis=0, return_index=True)
    tri = tri[np.sort(first)]
    # renumber the surviving clusters densely (the -1 bucket of unused vertices goes here)
    alive = np.unique(tri)
    remap = np.full(len(uniq), -1, np.int64)
    remap[alive] = np.arange(len(alive))
    return mean[alive], remap[tri]
