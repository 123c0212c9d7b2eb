"""Bounding volume hierarchy: binned-SAH build on the host, flattened depth-first for OpenCL.

The build is vectorised over a whole tree level at a time: every open node of a level bins its
triangles' centroids (``n_bins`` per axis) in one pass of numpy over all their triangles, sweeps
the bins for the surface-area heuristic (MacDonald and Booth 1990; binning after Wald 2007, "On
fast construction of SAH-based bounding volume hierarchies"), and partitions its range of the
triangle order in place. A node with more than ``leaf_size`` triangles is always split (the SAH
chooses where, not whether); one whose centroids all coincide is split at the middle of its range
instead, so identical, collinear or single triangles terminate. Nodes at ``max_depth`` become
leaves whatever their size, which bounds the traversal stack (``BVH_STACK_SIZE`` in kernels/bvh.h).

Flattened layout (``NODE_DTYPE``, mirrored by ``bvh_node_t``): depth-first, the left child of an
interior node directly follows it and ``offset`` holds the right child's index; a leaf has
``count > 0`` and holds triangles ``offset .. offset + count - 1`` of the leaf-ordered arrays,
whose original triangle ids are ``tri_ids``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NODE_DTYPE = np.dtype([("bmin", np.float32, 3), ("offset", np.int32),
                       ("bmax", np.float32, 3), ("count", np.int32)])

#: The traversal kernels' stack size (kernels/bvh.h, ``BVH_STACK_SIZE``). A ray visiting a node at
#: depth d has at most d entries pushed, so trees no deeper than this minus one cannot overflow it.
STACK_SIZE = 64


@dataclass
class BVH:
    """A flattened BVH over a triangle mesh.

    Attributes
    ----------
    nodes : ndarray of NODE_DTYPE, shape (n_nodes,)
        Depth-first nodes; node 0 is the root. Empty for a mesh without triangles.
    tri_verts : ndarray of float32, shape (n_tris, 3, 3)
        Triangle vertices (v0, v1, v2) in leaf order.
    tri_ids : ndarray of int32, shape (n_tris,)
        Original index of each leaf-ordered triangle.
    depth : int
        Depth of the deepest leaf (the root has depth 0).
    """

    nodes: np.ndarray
    tri_verts: np.ndarray
    tri_ids: np.ndarray
    depth: int

    @property
    def n_tris(self) -> int:
        return int(len(self.tri_ids))


def triangle_soup(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Per-triangle vertex coordinates, shape (n_tris, 3, 3) float32, from an indexed mesh."""
    vertices = np.asarray(vertices, dtype=np.float32)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must have shape (n, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"faces must have shape (m, 3), got {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"faces index vertices outside 0..{len(vertices) - 1}")
    return vertices[faces.astype(np.int64)]


def build_bvh(tris: np.ndarray, leaf_size: int = 4, n_bins: int = 16,
              max_depth: int = STACK_SIZE - 1) -> BVH:
    """Build a binned-SAH BVH over a triangle soup.

    Parameters
    ----------
    tris : array-like of shape (n_tris, 3, 3)
        Triangle vertices; see :func:`triangle_soup` for indexed meshes.
    leaf_size : int, default=4
        Nodes with at most this many triangles become leaves.
    n_bins : int, default=16
        SAH bins per axis.
    max_depth : int, default=63
        Nodes at this depth become leaves regardless of size; at most ``STACK_SIZE - 1``.
    """
    tris = np.ascontiguousarray(tris, dtype=np.float32)
    if tris.ndim != 3 or tris.shape[1:] != (3, 3):
        raise ValueError(f"tris must have shape (n_tris, 3, 3), got {tris.shape}")
    if not np.all(np.isfinite(tris)):
        raise ValueError("tris holds NaN or infinite coordinates")
    if leaf_size < 1:
        raise ValueError(f"leaf_size must be at least 1, got {leaf_size}")
    if n_bins < 2:
        raise ValueError(f"n_bins must be at least 2, got {n_bins}")
    if not 0 <= max_depth <= STACK_SIZE - 1:
        raise ValueError(f"max_depth must be in 0..{STACK_SIZE - 1}, got {max_depth}")
    n = len(tris)
    if n == 0:
        return BVH(np.zeros(0, NODE_DTYPE), tris.copy(), np.zeros(0, np.int32), 0)
    lo, hi = tris.min(axis=1), tris.max(axis=1)          # exact float32 triangle bounds
    centroid = 0.5 * (lo.astype(np.float64) + hi.astype(np.float64))
    tree = _build_levels(lo, hi, centroid, leaf_size, n_bins, max_depth)
    nodes = _flatten(tree)
    order = tree["order"]
    return BVH(nodes, tris[order], order.astype(np.int32), int(tree["depth"].max()))


def _segment_ids(starts: np.ndarray, counts: np.ndarray) -> tuple:
    """Positions covered by the ranges [start, start + count) in order, and each one's range."""
    seg = np.repeat(np.arange(len(starts)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    pos = np.repeat(starts, counts) + (np.arange(len(seg)) - first)
    return pos, seg


def _half_area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    e = np.maximum(hi - lo, 0.0)
    return e[..., 0] * e[..., 1] + e[..., 1] * e[..., 2] + e[..., 2] * e[..., 0]


def _group_bounds(key, lo, hi, n_groups, presorted=False):
    """Per-group min of lo and max of hi, (n_groups, 3); empty groups get +inf / -inf.

    Sorting and reduceat is several times faster than ``np.minimum.at`` on these sizes."""
    order = None if presorted else np.argsort(key, kind="stable")
    k = key if presorted else key[order]
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    gmin = np.full((n_groups, lo.shape[1]), np.inf, dtype=lo.dtype)
    gmax = np.full((n_groups, hi.shape[1]), -np.inf, dtype=hi.dtype)
    gmin[k[starts]] = np.minimum.reduceat(lo if presorted else lo[order], starts, axis=0)
    gmax[k[starts]] = np.maximum.reduceat(hi if presorted else hi[order], starts, axis=0)
    return gmin, gmax


def _best_splits(c, tlo, thi, seg, n_seg, n_bins):
    """Best SAH (axis, bin split) per segment (seg must be sorted); split = 0 where no binned
    split exists. Returns axis (n_seg,), split (n_seg,) and each triangle's bins (m, 3).
    """
    cmin, cmax = _group_bounds(seg, c, c, n_seg, presorted=True)
    extent = cmax - cmin
    scale = np.where(extent > 0, n_bins / np.where(extent > 0, extent, 1.0), 0.0)
    bins = np.clip(((c - cmin[seg]) * scale[seg]).astype(np.int64), 0, n_bins - 1)
    cost = np.full((n_seg, 3, n_bins - 1), np.inf)
    for a in range(3):
        key = seg * n_bins + bins[:, a]
        count = np.bincount(key, minlength=n_seg * n_bins).reshape(n_seg, n_bins)
        blo, bhi = _group_bounds(key, tlo, thi, n_seg * n_bins)
        blo, bhi = blo.reshape(n_seg, n_bins, 3), bhi.reshape(n_seg, n_bins, 3)
        # Left sides take bins [0, k), right sides bins [k, n_bins), for k = 1 .. n_bins - 1.
        n_left = np.cumsum(count, axis=1)[:, :-1]
        n_right = np.cumsum(count[:, ::-1], axis=1)[:, ::-1][:, 1:]
        a_left = _half_area(np.minimum.accumulate(blo, axis=1),
                            np.maximum.accumulate(bhi, axis=1))[:, :-1]
        a_right = _half_area(np.minimum.accumulate(blo[:, ::-1], axis=1)[:, ::-1],
                             np.maximum.accumulate(bhi[:, ::-1], axis=1)[:, ::-1])[:, 1:]
        valid = (n_left > 0) & (n_right > 0)
        cost[:, a] = np.where(valid, np.where(valid, a_left, 0) * n_left
                              + np.where(valid, a_right, 0) * n_right, np.inf)
    flat = cost.reshape(n_seg, -1).argmin(axis=1)
    axis, split = flat // (n_bins - 1), flat % (n_bins - 1) + 1
    ok = np.isfinite(cost.reshape(n_seg, -1)[np.arange(n_seg), flat])
    return axis, np.where(ok, split, 0), bins


def _build_levels(lo, hi, centroid, leaf_size, n_bins, max_depth) -> dict:
    """Top-down build, one level of nodes per iteration; returns the tree in BFS node order."""
    n = len(lo)
    order = np.arange(n, dtype=np.int64)
    # Per-node columns, appended level by level.
    col = {k: [] for k in ("start", "count", "left", "right", "depth", "bmin", "bmax")}
    level_start = np.array([0]); level_count = np.array([n]); level_ids = np.array([0])
    n_nodes, depth = 1, 0
    while len(level_ids):
        pos, seg = _segment_ids(level_start, level_count)
        tri = order[pos]
        n_seg = len(level_ids)
        bmin, bmax = _group_bounds(seg, lo[tri], hi[tri], n_seg, presorted=True)
        split_me = (level_count > leaf_size) & (depth < max_depth)
        left = np.full(n_seg, -1, np.int64)
        right = np.full(n_seg, -1, np.int64)
        n_split = int(split_me.sum())
        left[split_me] = n_nodes + 2 * np.arange(n_split)
        right[split_me] = left[split_me] + 1
        for k, v in (("start", level_start), ("count", level_count), ("left", left),
                     ("right", right), ("depth", np.full(n_seg, depth)), ("bmin", bmin),
                     ("bmax", bmax)):
            col[k].append(v)
        if n_split == 0:
            break
        # Keep only the triangles of nodes being split, renumbered 0 .. n_split - 1.
        keep = split_me[seg]
        renum = np.cumsum(split_me) - 1
        pos, tri, s = pos[keep], tri[keep], renum[seg[keep]]
        starts, counts = level_start[split_me], level_count[split_me]
        axis, split, bins = _best_splits(centroid[tri], lo[tri].astype(np.float64),
                                         hi[tri].astype(np.float64), s, n_split, n_bins)
        goes_right = bins[np.arange(len(tri)), axis[s]] >= split[s]
        # No binned split (all centroids equal): the second half of the range goes right.
        rank = pos - starts[s]
        median = split[s] == 0
        goes_right[median] = rank[median] >= counts[s][median] // 2
        perm = np.lexsort((goes_right, s))              # stable: segments stay in place
        order[pos] = tri[perm]
        n_left = counts - np.bincount(s, weights=goes_right, minlength=n_split).astype(np.int64)
        level_start = np.stack([starts, starts + n_left], axis=1).ravel()
        level_count = np.stack([n_left, counts - n_left], axis=1).ravel()
        level_ids = np.arange(n_nodes, n_nodes + 2 * n_split)
        n_nodes += 2 * n_split
        depth += 1
    tree = {k: np.concatenate(v) for k, v in col.items()}
    tree["order"] = order
    return tree


def _flatten(tree: dict) -> np.ndarray:
    """Depth-first order: left child at parent + 1, right child after the left subtree."""
    left, right, depth = tree["left"], tree["right"], tree["depth"]
    n = len(left)
    size = np.ones(n, np.int64)
    interior = left >= 0
    for d in range(int(depth.max()), -1, -1):           # subtree sizes, bottom up
        p = np.nonzero(interior & (depth == d))[0]
        size[p] = 1 + size[left[p]] + size[right[p]]
    dfs = np.zeros(n, np.int64)
    for d in range(int(depth.max()) + 1):               # positions, top down
        p = np.nonzero(interior & (depth == d))[0]
        dfs[left[p]] = dfs[p] + 1
        dfs[right[p]] = dfs[p] + 1 + size[left[p]]
    nodes = np.zeros(n, NODE_DTYPE)
    nodes["bmin"][dfs] = tree["bmin"]
    nodes["bmax"][dfs] = tree["bmax"]
    nodes["offset"][dfs] = np.where(interior, dfs[np.maximum(right, 0)], tree["start"])
    nodes["count"][dfs] = np.where(interior, 0, tree["count"])
    return nodes
