"""The L-trees of SDRC: every record's radiance samples indexed by direction.

The thesis builds one kd-tree in (phi, theta) per record. Two equivalent batched searches here,
both exact, comparing unit vectors (no pole at the normal, no wrap at phi = 2 pi):

- host (:func:`nearest_kdtree`): one kd-tree over the points (w_x, w_y, w_z, S k) of the sample
  directions w of record k; with S = 4 larger than any chord between unit vectors (at most 2),
  the nearest point to (w, S k) is record k's sample nearest to w in angle (the chord
  2 sin(angle / 2) grows with the angle);
- device (kernel ``ltree_nearest`` in ``kernels/cache_ltree.cl``, :func:`nearest_device`):
  samples grouped by record, each query scanning its record's few tens of samples.

The store is re-sorted by record and the search structure rebuilt after each wave.

Memory caps (per record and in total) drop insertions beyond them in a deterministic order;
dropped samples are still used for the lookup that traced them, so a tiny cap costs time, not
correctness.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import pyopencl as cl
from scipy.spatial import cKDTree

from ..core.launch import global_size

_RECORD_SPACING = 4.0


def chord_to_angle(chord: np.ndarray) -> np.ndarray:
    return 2.0 * np.arcsin(np.clip(np.asarray(chord) / 2.0, 0.0, 1.0))


def octahedral_cells(dirs: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Cell of each direction in an octahedral grid of cells about ``alpha`` radians wide.

    Returns int64 (n, 3): (level, iu, iv). The octahedral map sends the sphere's 4 pi sr onto
    the square [-1, 1]^2 (about pi sr per unit area), so a cell of side alpha / sqrt(pi) spans
    about alpha; levels are powers of two so equal tolerances share cells (at most 2^16 a side).
    """
    d = np.asarray(dirs, np.float64)
    d = d / np.abs(d).sum(axis=1, keepdims=True)
    u, v = d[:, 0].copy(), d[:, 1].copy()
    low = d[:, 2] < 0
    u[low] = (1 - np.abs(d[low, 1])) * np.where(d[low, 0] >= 0, 1.0, -1.0)
    v[low] = (1 - np.abs(d[low, 0])) * np.where(d[low, 1] >= 0, 1.0, -1.0)
    h = np.maximum(np.asarray(alpha, np.float64), 1e-6) / np.sqrt(np.pi)
    level = np.clip(np.ceil(np.log2(2.0 / h)), 0, 16).astype(np.int64)
    cells = 2.0 ** level
    iu = np.minimum(np.floor((u + 1) / 2 * cells), cells - 1).astype(np.int64)
    iv = np.minimum(np.floor((v + 1) / 2 * cells), cells - 1).astype(np.int64)
    return np.stack([level, iu, iv], axis=1)


def cell_keys(record: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """One int64 per (record, level, iu, iv): 26 + 5 + 16 + 16 bits."""
    record = np.asarray(record, np.int64)
    if len(record) and record.max() >= 1 << 26:
        raise ValueError(f"record ids must be below 2**26, got {record.max()}")
    return (record << 37) | (cells[:, 0] << 32) | (cells[:, 1] << 16) | cells[:, 2]


def nearest_kdtree(rec_of_sample, sample_dirs, q_rec, q_dir) -> tuple:
    """Host search: (index of the nearest sample of the query's record, angle), (-1, inf) for
    a record without samples."""
    q_rec = np.asarray(q_rec, np.int64)
    idx = np.full(len(q_rec), -1, np.int64)
    ang = np.full(len(q_rec), np.inf)
    if len(rec_of_sample) == 0 or len(q_rec) == 0:
        return idx, ang
    tree = cKDTree(np.column_stack([sample_dirs, _RECORD_SPACING * np.asarray(rec_of_sample)]),
                   balanced_tree=False, compact_nodes=False)
    q = np.column_stack([np.asarray(q_dir, np.float64), _RECORD_SPACING * q_rec])
    chord, j = tree.query(q, distance_upper_bound=2.0 + 1e-9, workers=-1)
    found = np.isfinite(chord)
    idx[found] = j[found]
    ang[found] = chord_to_angle(chord[found])
    return idx, ang


def nearest_device(rt, offset: np.ndarray, sample_dirs: np.ndarray, q_rec, q_dir,
                   local_size: int = 64) -> tuple:
    """Device search over samples sorted by record (``offset``: CSR row starts, length
    n_records + 1). Same results as :func:`nearest_kdtree` up to fp32 rounding."""
    q_rec = np.ascontiguousarray(q_rec, np.int32)
    n = len(q_rec)
    idx = np.full(n, -1, np.int64)
    ang = np.full(n, np.inf)
    if n == 0 or len(sample_dirs) == 0:
        return idx, ang
    mf = cl.mem_flags

    def buf(a):
        return cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=a)
    best = np.empty(n, np.int32)
    chord2 = np.empty(n, np.float32)
    d_best = cl.Buffer(rt.ctx, mf.WRITE_ONLY, best.nbytes)
    d_c = cl.Buffer(rt.ctx, mf.WRITE_ONLY, chord2.nbytes)
    knl = rt.kernel("cache_ltree.cl", "ltree_nearest")
    limit = knl.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, rt.device)
    ls = (int(min(local_size, limit)),)
    knl(rt.queue, (global_size(n, ls),), ls, np.int32(n),
        buf(np.ascontiguousarray(offset, np.int32)),
        buf(np.ascontiguousarray(sample_dirs, np.float32)), buf(q_rec),
        buf(np.ascontiguousarray(q_dir, np.float32)), d_best, d_c)
    cl.enqueue_copy(rt.queue, best, d_best)
    cl.enqueue_copy(rt.queue, chord2, d_c)
    found = best >= 0
    idx[found] = best[found]
    ang[found] = chord_to_angle(np.sqrt(chord2[found].astype(np.float64)))
    return idx, ang


class LTreeStore:
    """Radiance samples of ``n_records`` records: direction, RGB radiance, hit distance.

    Parameters
    ----------
    n_records : int
    max_per_record : int, optional
        Cap on the samples stored per record (None: no cap).
    max_total : int, optional
        Cap on all samples stored (None: no cap).
    rt : Runtime, optional
        Search on this device (kernel ``ltree_nearest``); None: on the host (kd-tree).
    """

    def __init__(self, n_records: int, max_per_record: Optional[int] = None,
                 max_total: Optional[int] = None, rt=None):
        self.rt = rt
        self.n_records = int(n_records)
        self.max_per_record = max_per_record
        self.max_total = max_total
        self.record = np.zeros(0, np.int64)
        self.direction = np.zeros((0, 3))
        self.radiance = np.zeros((0, 3))
        self.distance = np.zeros(0)
        self.count = np.zeros(self.n_records, np.int64)
        self._tree = None

    @property
    def size(self) -> int:
        return len(self.record)

    def insert(self, record, dirs, radiance, distance) -> np.ndarray:
        """Store samples in the given order as far as the caps allow; returns the kept mask."""
        record = np.asarray(record, np.int64)
        keep = np.ones(len(record), bool)
        if self.max_per_record is not None and len(record):
            order = np.argsort(record, kind="stable")
            r = record[order]
            first = np.searchsorted(r, r, side="left")
            rank = np.empty(len(r), np.int64)
            rank[order] = np.arange(len(r)) - first
            keep &= rank < self.max_per_record - self.count[record]
        if self.max_total is not None:
            room = max(0, self.max_total - self.size)
            keep &= np.cumsum(keep) <= room
        if keep.any():
            self.record = np.concatenate([self.record, record[keep]])
            self.direction = np.concatenate([self.direction, np.asarray(dirs, np.float64)[keep]])
            self.radiance = np.concatenate([self.radiance, np.asarray(radiance, np.float64)[keep]])
            self.distance = np.concatenate([self.distance, np.asarray(distance, np.float64)[keep]])
            np.add.at(self.count, record[keep], 1)
            self._tree = None
        return keep

    def nearest(self, record, dirs) -> tuple:
        """For each (record, unit direction): index of the record's nearest stored sample and the
        angle to it in radians; (-1, inf) where the record holds no sample."""
        if self.rt is None:
            return nearest_kdtree(self.record, self.direction, record, dirs)
        if self._tree is None:  # group the samples by record (stable: insertion order kept)
            order = np.argsort(self.record, kind="stable")
            offset = np.concatenate([[0], np.cumsum(np.bincount(self.record,
                                                                minlength=self.n_records))])
            self._tree = (order, offset, self.direction[order])
        order, offset, dirs_sorted = self._tree
        j, ang = nearest_device(self.rt, offset, dirs_sorted, record, dirs)
        return np.where(j >= 0, order[np.maximum(j, 0)], -1), ang

    def nbytes(self) -> int:
        return int(self.record.nbytes + self.direction.nbytes + self.radiance.nbytes
                   + self.distance.nbytes)
