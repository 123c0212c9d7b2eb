"""SDRC's directional cells: every record's radiance samples binned in octahedral cells, one cell
a (record, iu, iv) key in an open-addressing hash table that the device reads in O(1).

The table's keys live on the host too (numpy mirror), because new keys are inserted on the host,
in one vectorised pass a wave (rounds of linear probing: in each round every pending key tries its
next slot and the first claimant of a free slot takes it). The device holds the same keys and the
cells' radiance sums and counts; a wave's new samples are scattered into it by ``sdrc_cells_add``
(one work item a slot, so no atomics). The numpy functions here mirror ``kernels/sdrc.cl``'s hash
and cell maps bit for bit (fp32), so tests can search the table by brute force on the host.

Which slot a key lands in depends on the order keys arrive, but what a lookup returns does not:
results depend only on the set of keys and the samples added to them.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import pyopencl as cl

from ..core.launch import global_size

MAX_LOAD = 0.5
MAX_RES = 1 << 15


def _u32(x) -> np.ndarray:
    return np.asarray(x).astype(np.uint32)


def cell_hash(hi, lo) -> np.ndarray:
    """``sdrc_hash`` of the kernel, in uint32 numpy arithmetic (wrapping like C)."""
    hi, lo = _u32(hi), _u32(lo)
    with np.errstate(over="ignore"):
        h = (hi * np.uint32(0x9E3779B1)) ^ (lo + np.uint32(0x7F4A7C15) + (hi << np.uint32(6))
                                            + (hi >> np.uint32(2)))
        h ^= h >> np.uint32(16)
        h *= np.uint32(0x85EBCA6B)
        h ^= h >> np.uint32(13)
        h *= np.uint32(0xC2B2AE35)
        h ^= h >> np.uint32(16)
    return h


def octahedral_cell(dirs, res) -> np.ndarray:
    """``sdrc_cell`` of the kernel in fp32: (iu << 16 | iv) of each unit direction in a
    res x res octahedral grid (res one per direction or one for all)."""
    d = np.asarray(dirs, np.float32).reshape(-1, 3)
    res = np.broadcast_to(np.asarray(res, np.int64), (len(d),))
    s = np.abs(d[:, 0]) + np.abs(d[:, 1]) + np.abs(d[:, 2])
    u, v = d[:, 0] / s, d[:, 1] / s
    low = d[:, 2] < 0
    one = np.float32(1)
    uu = (one - np.abs(v)) * np.where(u >= 0, one, -one)
    vv = (one - np.abs(u)) * np.where(v >= 0, one, -one)
    u, v = np.where(low, uu, u), np.where(low, vv, v)
    r = res.astype(np.float32)
    iu = np.clip(np.floor((u + one) * np.float32(0.5) * r).astype(np.int64), 0, res - 1)
    iv = np.clip(np.floor((v + one) * np.float32(0.5) * r).astype(np.int64), 0, res - 1)
    return ((iu << 16) | iv).astype(np.uint32)


def cell_resolution(phong_exponent, cells_per_lobe, tolerance: float) -> np.ndarray:
    """Cells a side of the octahedral map for a lobe as wide as Phong ``phong_exponent``:
    a cell spans tolerance^2 / M of the lobe's solid angle 2 pi / (n + 1) (the inverse of
    its peak pdf); the map gives a square of side h about pi h^2 sr, and the sphere is 2 x 2."""
    n = np.maximum(np.asarray(phong_exponent, np.float64), 0.0)
    omega = tolerance ** 2 * 2.0 * np.pi / ((n + 1.0) * np.asarray(cells_per_lobe, np.float64))
    h = np.sqrt(omega / np.pi)
    return np.clip(np.ceil(2.0 / h), 1, MAX_RES).astype(np.int32)


class CellTable:
    """The hash table of directional cells, on the device with its keys mirrored on the host.

    Parameters
    ----------
    rt : Runtime
    capacity : int
        Initial slots (rounded up to a power of two); the table doubles when more than
        MAX_LOAD of it is used.
    """

    def __init__(self, rt, capacity: int = 1 << 14):
        self.rt = rt
        self.capacity = 1 << max(4, int(np.ceil(np.log2(max(16, capacity)))))
        self.key_hi = np.zeros(self.capacity, np.uint32)
        self.key_lo = np.zeros(self.capacity, np.uint32)
        self.sum = np.zeros((self.capacity, 3), np.float32)
        self.count = np.zeros(self.capacity, np.int32)
        self.used = 0
        self.samples = 0
        self._upload()

    @property
    def mask(self) -> np.uint32:
        return np.uint32(self.capacity - 1)

    def nbytes(self) -> int:
        return int(self.capacity * (4 + 4 + 12 + 4))

    def _upload(self) -> None:
        mf = cl.mem_flags
        ctx = self.rt.ctx
        self.d_hi, self.d_lo, self.d_sum, self.d_count = (
            cl.Buffer(ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=a)
            for a in (self.key_hi, self.key_lo, self.sum, self.count))

    def device_args(self) -> tuple:
        """(key_hi, key_lo, mask) as the kernels take them, then (cell_sum, cell_count)."""
        return self.d_hi, self.d_lo, self.mask, self.d_sum, self.d_count

    def find(self, hi, lo) -> np.ndarray:
        """Slot of each key (-1: absent), on the host."""
        hi, lo = _u32(hi), _u32(lo)
        slot = np.full(len(hi), -1, np.int64)
        pos = (cell_hash(hi, lo) & self.mask).astype(np.int64)
        pending = np.arange(len(hi))
        while len(pending):
            s = pos[pending]
            h = self.key_hi[s]
            match = (h == hi[pending]) & (self.key_lo[s] == lo[pending])
            slot[pending[match]] = s[match]
            go = (h != 0) & ~match
            pos[pending[go]] = (s[go] + 1) & (self.capacity - 1)
            pending = pending[go]
        return slot

    def _place(self, hi: np.ndarray, lo: np.ndarray) -> np.ndarray:
        """Insert keys known to be absent and distinct; returns their slots."""
        slot = np.empty(len(hi), np.int64)
        pos = (cell_hash(hi, lo) & self.mask).astype(np.int64)
        pending = np.arange(len(hi))
        while len(pending):
            s = pos[pending]
            free = self.key_hi[s] == 0
            cand, cs = pending[free], s[free]
            taken, first = np.unique(cs, return_index=True)
            won = cand[first]
            self.key_hi[taken], self.key_lo[taken] = hi[won], lo[won]
            slot[won] = taken
            lost = np.ones(len(pending), bool)
            lost[np.flatnonzero(free)[first]] = False
            pending = pending[lost]
            pos[pending] = (pos[pending] + 1) & (self.capacity - 1)
        self.used += len(hi)
        return slot

    def _grow(self, need: int) -> None:
        cap = self.capacity
        while need > MAX_LOAD * cap:
            cap *= 2
        if cap == self.capacity:
            return
        live = np.flatnonzero(self.key_hi)
        hi, lo, s, c = self.key_hi[live], self.key_lo[live], self.sum[live], self.count[live]
        self.capacity = cap
        self.key_hi = np.zeros(cap, np.uint32)
        self.key_lo = np.zeros(cap, np.uint32)
        self.sum = np.zeros((cap, 3), np.float32)
        self.count = np.zeros(cap, np.int32)
        self.used = 0
        slot = self._place(hi, lo)
        self.sum[slot], self.count[slot] = s, c
        self._upload()

    def add(self, record, cell, radiance) -> None:
        """Add samples (record id, cell, RGB) to their cells, creating the cells they need."""
        record = np.asarray(record, np.int64)
        if len(record) == 0:
            return
        hi = _u32(record + 1)
        lo = _u32(cell)
        key = (hi.astype(np.uint64) << np.uint64(32)) | lo.astype(np.uint64)
        uk, inv = np.unique(key, return_inverse=True)
        inv = inv.reshape(-1)
        rad = np.asarray(radiance, np.float64)
        add_sum = np.stack([np.bincount(inv, rad[:, c], len(uk)) for c in range(3)], axis=1)
        add_count = np.bincount(inv, minlength=len(uk)).astype(np.int32)
        uhi = (uk >> np.uint64(32)).astype(np.uint32)
        ulo = (uk & np.uint64(0xFFFFFFFF)).astype(np.uint32)
        slot = self.find(uhi, ulo)
        new = slot < 0
        if new.any():
            before = self.capacity
            self._grow(self.used + int(new.sum()))
            if self.capacity != before:
                slot = self.find(uhi, ulo)
            slot[new] = self._place(uhi[new], ulo[new])
        add_sum = add_sum.astype(np.float32)
        self.sum[slot] += add_sum
        self.count[slot] += add_count
        self.samples += len(record)
        self._scatter(slot, uhi, ulo, add_sum, add_count)

    def _scatter(self, slot, hi, lo, add_sum, add_count) -> None:
        rt, mf = self.rt, cl.mem_flags

        def buf(a):
            return cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a))
        n = len(slot)
        knl = rt.kernel("sdrc.cl", "sdrc_cells_add")
        knl(rt.queue, (global_size(n, (64,)),), (64,), np.int32(n), buf(slot.astype(np.int32)),
            buf(hi), buf(lo), buf(add_sum), buf(add_count), self.d_hi, self.d_lo, self.d_sum,
            self.d_count)

    def download(self) -> tuple:
        """The device's (key_hi, key_lo, sum, count) (for tests: they equal the host mirror)."""
        out = (np.empty_like(self.key_hi), np.empty_like(self.key_lo), np.empty_like(self.sum),
               np.empty_like(self.count))
        for a, b in zip(out, (self.d_hi, self.d_lo, self.d_sum, self.d_count)):
            cl.enqueue_copy(self.rt.queue, a, b)
        return out

    def mean(self, record, cell) -> tuple:
        """Host lookup: (mean RGB, count) of each (record, cell); count 0 where absent."""
        slot = self.find(_u32(np.asarray(record, np.int64) + 1), _u32(cell))
        c = np.where(slot >= 0, self.count[np.maximum(slot, 0)], 0)
        m = np.where(c[:, None] > 0, self.sum[np.maximum(slot, 0)] / np.maximum(c, 1)[:, None], 0)
        return m, c


def table_capacity_for(cells: Optional[int]) -> int:
    return 1 << 14 if not cells else 1 << int(np.ceil(np.log2(max(16, cells / MAX_LOAD))))


def lookup_device(table: CellTable, rec_res: np.ndarray, q_rec, q_dir,
                  local_size: Optional[int] = None) -> tuple:
    """Kernel ``sdrc_lookup``: (cell, slot, mean RGB, count) of each (record, direction)."""
    rt = table.rt
    q_rec = np.ascontiguousarray(q_rec, np.int32)
    n = len(q_rec)
    cell = np.zeros(n, np.uint32)
    slot = np.full(n, -1, np.int32)
    mean = np.zeros((n, 3), np.float32)
    count = np.zeros(n, np.int32)
    if n == 0:
        return cell, slot, mean, count
    mf = cl.mem_flags

    def buf(a):
        return cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a))
    outs = [cl.Buffer(rt.ctx, mf.WRITE_ONLY, a.nbytes) for a in (cell, slot, mean, count)]
    knl = rt.kernel("sdrc.cl", "sdrc_lookup")
    ls = None if local_size is None else (int(local_size),)
    gs = n if ls is None else global_size(n, ls)
    t_hi, t_lo, mask, t_sum, t_count = table.device_args()
    knl(rt.queue, (gs,), ls, np.int32(n), buf(q_rec), buf(np.asarray(q_dir, np.float32)),
        buf(np.asarray(rec_res, np.int32)), t_hi, t_lo, mask, t_sum, t_count, *outs)
    for a, b in zip((cell, slot, mean, count), outs):
        cl.enqueue_copy(rt.queue, a, b)
    return cell, slot, mean, count


from ..selfcheck import check  # noqa: E402  (the selfcheck registry)


@check("sdrc: directional cell lookup vs brute-force search")
def _selfcheck(rt) -> tuple:
    """Cells filled in two batches (the table grows), then looked up: each query's slot must be
    the one table entry holding (record, cell) found by scanning every entry, and its mean the
    host's; error: the fraction of wrong slots plus the largest relative error of a mean."""
    rng = np.random.default_rng(5)
    n_rec, n, n_q = (4, 30, 40) if rt.oclgrind else (40, 2000, 5000)
    res = rng.integers(1, 60, n_rec).astype(np.int32)
    table = CellTable(rt, 16)
    recs, dirs = [], []
    for _ in range(2):
        r = rng.integers(0, n_rec - 1, n)
        d = rng.normal(size=(n, 3))
        d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)
        table.add(r, octahedral_cell(d, res[r]), rng.uniform(0, 2, (n, 3)).astype(np.float32))
        recs.append(r), dirs.append(d)
    q_rec = rng.integers(0, n_rec, n_q).astype(np.int32)
    q_dir = rng.normal(size=(n_q, 3))
    q_dir = (q_dir / np.linalg.norm(q_dir, axis=1, keepdims=True)).astype(np.float32)
    q_rec[:10], q_dir[:10] = np.concatenate(recs)[:10], np.concatenate(dirs)[:10]
    cell, slot, mean, _ = lookup_device(table, res, q_rec, q_dir)
    live = np.flatnonzero(table.key_hi)
    match = (table.key_hi[live][None] == (q_rec[:, None] + 1).astype(np.uint32)) & (
        table.key_lo[live][None] == cell[:, None])
    want = np.where(match.any(axis=1), live[np.argmax(match, axis=1)], -1)
    found = want >= 0
    host_mean = table.sum[want[found]] / table.count[want[found]][:, None]
    err = float(np.max(np.abs(mean[found] - host_mean) / np.maximum(host_mean, 1e-6),
                       initial=0.0))
    return float(np.mean(slot != want)) + err, 1e-5
