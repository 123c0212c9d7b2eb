"""The L-trees of SDRC: every record's radiance samples indexed by direction.

The thesis builds one kd-tree in (phi, theta) per record. Here all records share one kd-tree
over the points (w_x, w_y, w_z, S k) of unit sample directions w of record k: with S = 4 larger
than any chord between unit vectors (at most 2), the nearest point to (w, S k) is the sample of
record k nearest to w in angle (the chord 2 sin(angle / 2) grows with the angle), with no pole
at the normal and no wrap at phi = 2 pi. One tree answers a whole batch of lookups at once;
it is rebuilt after each wave of insertions.

Memory caps (per record and in total) drop insertions beyond them in a deterministic order;
dropped samples are still used for the lookup that traced them, so a tiny cap costs time, not
correctness.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from scipy.spatial import cKDTree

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


class LTreeStore:
    """Radiance samples of ``n_records`` records: direction, RGB radiance, hit distance.

    Parameters
    ----------
    n_records : int
    max_per_record : int, optional
        Cap on the samples stored per record (None: no cap).
    max_total : int, optional
        Cap on all samples stored (None: no cap).
    """

    def __init__(self, n_records: int, max_per_record: Optional[int] = None,
                 max_total: Optional[int] = None):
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
        record = np.asarray(record, np.int64)
        idx = np.full(len(record), -1, np.int64)
        ang = np.full(len(record), np.inf)
        if self.size == 0 or len(record) == 0:
            return idx, ang
        if self._tree is None:
            self._tree = cKDTree(np.column_stack([self.direction,
                                                  _RECORD_SPACING * self.record]))
        q = np.column_stack([np.asarray(dirs, np.float64), _RECORD_SPACING * record])
        chord, j = self._tree.query(q, distance_upper_bound=2.0 + 1e-9)
        found = np.isfinite(chord)
        idx[found] = j[found]
        ang[found] = chord_to_angle(chord[found])
        return idx, ang

    def nbytes(self) -> int:
        return int(self.record.nbytes + self.direction.nbytes + self.radiance.nbytes
                   + self.distance.nbytes)
