"""SDRC's directional cells: every record's radiance samples binned in octahedral cells, stored in
blocks of BLOCK x BLOCK cells, one block a (record, bu, bv) key in an open-addressing hash table
that the device reads in O(1). Blocks, because the shade kernel's bilinear reconstruction reads
the 2 x 2 cells around a direction, which mostly lie in one block: one search instead of four.

The table's keys live on the host too (numpy mirror), because new keys are inserted on the host,
in one vectorised pass a wave (rounds of linear probing: in each round every pending key tries its
next slot and the first claimant of a free slot takes it). The device holds the same keys and the
cells' radiance sums and counts; a wave's new samples are scattered into it by ``sdrc_cells_add``
(one work item a cell, so no atomics). The numpy functions here mirror ``kernels/sdrc.cl``'s hash,
cell and block maps bit for bit (fp32), so tests can search the table by brute force on the host.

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
BLOCK_SHIFT = 2   # kernels/sdrc.cl's SDRC_BLOCK_SHIFT
BLOCK = 1 << BLOCK_SHIFT
BLOCK_CELLS = BLOCK * BLOCK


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


def octahedral_position(dirs, res) -> tuple:
    """``sdrc_octahedral`` of the kernel in fp32: (x, y) of each unit direction in a res x res
    octahedral grid, cell (iu, iv) spanning [iu, iu + 1) x [iv, iv + 1) (res one per direction
    or one for all)."""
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
    return (u + one) * np.float32(0.5) * r, (v + one) * np.float32(0.5) * r


def octahedral_cell(dirs, res) -> np.ndarray:
    """``sdrc_cell`` of the kernel in fp32: (iu << 16 | iv) of each unit direction in a
    res x res octahedral grid (res one per direction or one for all)."""
    x, y = octahedral_position(dirs, res)
    res = np.broadcast_to(np.asarray(res, np.int64), (len(x),))
    iu = np.clip(np.floor(x).astype(np.int64), 0, res - 1)
    iv = np.clip(np.floor(y).astype(np.int64), 0, res - 1)
    return ((iu << 16) | iv).astype(np.uint32)


def block_of(cell) -> tuple:
    """(block key bu << 16 | bv, index in the block) of octahedral cells (iu << 16 | iv), as the
    kernel's ``sdrc_block_key`` and ``sdrc_sub``."""
    c = _u32(cell)
    iu, iv = c >> np.uint32(16), c & np.uint32(0xFFFF)
    key = ((iu >> np.uint32(BLOCK_SHIFT)) << np.uint32(16)) | (iv >> np.uint32(BLOCK_SHIFT))
    sub = ((iu & np.uint32(BLOCK - 1)) << np.uint32(BLOCK_SHIFT)) | (iv & np.uint32(BLOCK - 1))
    return key.astype(np.uint32), sub.astype(np.int64)


def cell_resolution(phong_exponent, cells_per_lobe, tolerance: float) -> np.ndarray:
    """Cells a side of the octahedral map for a lobe as wide as Phong ``phong_exponent``:
    a cell spans tolerance^2 / M of the lobe's solid angle 2 pi / (n + 1) (the inverse of
    its peak pdf); the map gives a square of side h about pi h^2 sr, and the sphere is 2 x 2."""
    n = np.maximum(np.asarray(phong_exponent, np.float64), 0.0)
    omega = tolerance ** 2 * 2.0 * np.pi / ((n + 1.0) * np.asarray(cells_per_lobe, np.float64))
    h = np.sqrt(omega / np.pi)
    return np.clip(np.ceil(2.0 / h), 1, MAX_RES).astype(np.int32)


class CellTable:
    """The hash table of directional cell blocks, on the device with its keys mirrored on the
    host.

    Parameters
    ----------
    rt : Runtime
    capacity : int
        Initial slots (blocks; rounded up to a power of two); the table doubles when more than
        MAX_LOAD of it is used.

    ``sum[slot, i]`` and ``count[slot, i]`` hold cell i (:func:`block_of`) of the block in slot.
    """

    def __init__(self, rt, capacity: int = 1 << 12):
        self.rt = rt
        self.capacity = 1 << max(4, int(np.ceil(np.log2(max(16, capacity)))))
        self._alloc(self.capacity)
        self.used = 0
        self.cells = 0
        self.samples = 0
        self._upload()

    def _alloc(self, cap: int) -> None:
        self.key_hi = np.zeros(cap, np.uint32)
        self.key_lo = np.zeros(cap, np.uint32)
        self.sum = np.zeros((cap, BLOCK_CELLS, 3), np.float32)
        self.count = np.zeros((cap, BLOCK_CELLS), np.int32)

    @property
    def mask(self) -> np.uint32:
        return np.uint32(self.capacity - 1)

    def nbytes(self) -> int:
        return int(self.capacity * (4 + 4 + BLOCK_CELLS * (12 + 4)))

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
        """Slot of each block key (-1: absent), on the host."""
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
        self._alloc(cap)
        self.used = 0
        slot = self._place(hi, lo)
        self.sum[slot], self.count[slot] = s, c
        self._upload()

    def _block_keys(self, record, cell) -> tuple:
        """(hi, lo, index in the block) of each (record, cell)."""
        lo, sub = block_of(cell)
        return _u32(np.asarray(record, np.int64) + 1), lo, sub

    def add(self, record, cell, radiance) -> None:
        """Add samples (record id, cell, RGB) to their cells, creating the blocks they need."""
        record = np.asarray(record, np.int64)
        if len(record) == 0:
            return
        # one pass over the samples groups them by cell; their blocks come from the (fewer)
        # distinct cells
        key = (_u32(record + 1).astype(np.uint64) << np.uint64(32)) | _u32(cell).astype(np.uint64)
        ucell_key, cinv = np.unique(key, return_inverse=True)
        cinv = cinv.reshape(-1)
        chi = (ucell_key >> np.uint64(32)).astype(np.uint32)
        blo, sub = block_of((ucell_key & np.uint64(0xFFFFFFFF)).astype(np.uint32))
        uk, binv = np.unique((chi.astype(np.uint64) << np.uint64(32)) | blo.astype(np.uint64),
                             return_inverse=True)
        uhi = (uk >> np.uint64(32)).astype(np.uint32)
        ulo = (uk & np.uint64(0xFFFFFFFF)).astype(np.uint32)
        slot = self.find(uhi, ulo)
        new = slot < 0
        new_slots = np.empty(0, np.int64)
        if new.any():
            before = self.capacity
            self._grow(self.used + int(new.sum()))
            if self.capacity != before:
                slot = self.find(uhi, ulo)
            new_slots = self._place(uhi[new], ulo[new])
            slot[new] = new_slots
        ucell = slot[binv.reshape(-1)] * BLOCK_CELLS + sub   # each cell's index in the flat arrays
        rad = np.asarray(radiance, np.float64)
        add_sum = np.stack([np.bincount(cinv, rad[:, c], len(ucell)) for c in range(3)],
                           axis=1).astype(np.float32)
        add_count = np.bincount(cinv, minlength=len(ucell)).astype(np.int32)
        flat_sum = self.sum.reshape(-1, 3)
        flat_count = self.count.reshape(-1)
        self.cells += int(np.count_nonzero(flat_count[ucell] == 0))
        flat_sum[ucell] += add_sum
        flat_count[ucell] += add_count
        self.samples += len(record)
        self._scatter(new_slots, uhi[new], ulo[new], ucell, add_sum, add_count)

    def _scatter(self, key_slot, hi, lo, cell, add_sum, add_count) -> None:
        rt, mf = self.rt, cl.mem_flags

        def buf(a, dtype):
            a = np.ascontiguousarray(a, dtype)
            if a.size == 0:
                a = np.zeros(1, dtype)   # a buffer may not be empty; the kernel reads none
            return cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=a)
        n_keys, n = len(key_slot), len(cell)
        knl = rt.kernel("sdrc.cl", "sdrc_cells_add")
        knl(rt.queue, (global_size(max(n_keys, n), (64,)),), (64,), np.int32(n_keys),
            buf(key_slot, np.int32), buf(hi, np.uint32), buf(lo, np.uint32), np.int32(n),
            buf(cell, np.int32), buf(add_sum, np.float32), buf(add_count, np.int32),
            self.d_hi, self.d_lo, self.d_sum, self.d_count)

    def download(self) -> tuple:
        """The device's (key_hi, key_lo, sum, count) (for tests: they equal the host mirror)."""
        out = (np.empty_like(self.key_hi), np.empty_like(self.key_lo), np.empty_like(self.sum),
               np.empty_like(self.count))
        for a, b in zip(out, (self.d_hi, self.d_lo, self.d_sum, self.d_count)):
            cl.enqueue_copy(self.rt.queue, a, b)
        return out

    def mean(self, record, cell) -> tuple:
        """Host lookup: (mean RGB, count) of each (record, cell); count 0 where absent."""
        hi, lo, sub = self._block_keys(record, cell)
        slot = self.find(hi, lo)
        at = np.maximum(slot, 0)
        c = np.where(slot >= 0, self.count[at, sub], 0)
        m = np.where(c[:, None] > 0, self.sum[at, sub] / np.maximum(c, 1)[:, None], 0)
        return m, c


def bilinear_reference(table: CellTable, rec_res: np.ndarray, q_rec, q_dir) -> tuple:
    """The shade kernel's record estimate on the host, by the definition: the samples of the
    2 x 2 cells whose centres bracket each direction's octahedral position (indices clamped to
    the map), each cell's weighted by the bilinear hat w_c at the direction:
    sum_c w_c S_c / sum_c w_c n_c (S_c, n_c the cell's radiance sum and count).
    Returns (RGB, ok); ok False where none of the four holds a sample."""
    q_rec = np.asarray(q_rec, np.int64)
    res = np.asarray(rec_res, np.int64)[q_rec]
    x, y = octahedral_position(q_dir, res)
    fx, fy = x - np.float32(0.5), y - np.float32(0.5)
    x0, y0 = np.floor(fx), np.floor(fy)
    tx, ty = (fx - x0).astype(np.float64), (fy - y0).astype(np.float64)
    acc = np.zeros((len(q_rec), 3))
    wsum = np.zeros(len(q_rec))
    for du, wu in ((0, 1 - tx), (1, tx)):
        for dv, wv in ((0, 1 - ty), (1, ty)):
            iu = np.clip(x0.astype(np.int64) + du, 0, res - 1)
            iv = np.clip(y0.astype(np.int64) + dv, 0, res - 1)
            mean, count = table.mean(q_rec, (iu << 16) | iv)
            w = np.where(count > 0, wu * wv, 0.0) * count
            acc += w[:, None] * mean
            wsum += w
    ok = wsum > 0
    return np.where(ok[:, None], acc / np.where(ok, wsum, 1.0)[:, None], 0.0), ok


def lookup_device(table: CellTable, rec_res: np.ndarray, q_rec, q_dir,
                  local_size: Optional[int] = None) -> tuple:
    """Kernel ``sdrc_lookup``: (cell, block slot, mean RGB, count, bilinear RGB, bilinear ok) of
    each (record, direction)."""
    rt = table.rt
    q_rec = np.ascontiguousarray(q_rec, np.int32)
    n = len(q_rec)
    cell = np.zeros(n, np.uint32)
    slot = np.full(n, -1, np.int32)
    mean = np.zeros((n, 3), np.float32)
    count = np.zeros(n, np.int32)
    interp = np.zeros((n, 3), np.float32)
    interp_ok = np.zeros(n, np.int32)
    outs_host = (cell, slot, mean, count, interp, interp_ok)
    if n == 0:
        return cell, slot, mean, count, interp, interp_ok.astype(bool)
    mf = cl.mem_flags

    def buf(a):
        return cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a))
    outs = [cl.Buffer(rt.ctx, mf.WRITE_ONLY, a.nbytes) for a in outs_host]
    knl = rt.kernel("sdrc.cl", "sdrc_lookup")
    ls = None if local_size is None else (int(local_size),)
    gs = n if ls is None else global_size(n, ls)
    t_hi, t_lo, mask, t_sum, t_count = table.device_args()
    knl(rt.queue, (gs,), ls, np.int32(n), buf(q_rec), buf(np.asarray(q_dir, np.float32)),
        buf(np.asarray(rec_res, np.int32)), t_hi, t_lo, mask, t_sum, t_count, *outs)
    for a, b in zip(outs_host, outs):
        cl.enqueue_copy(rt.queue, a, b)
    return cell, slot, mean, count, interp, interp_ok.astype(bool)


from ..selfcheck import check  # noqa: E402  (the selfcheck registry)


@check("sdrc: directional cell lookup vs brute-force search")
def _selfcheck(rt) -> tuple:
    """Cells filled in two batches (the table grows), then looked up: each query's slot must be
    the one table entry holding (record, block) found by scanning every entry, its mean the
    host's and its bilinear estimate :func:`bilinear_reference`'s; error: the fractions of wrong
    slots and of wrong "no estimate" flags plus the largest relative errors of means and
    estimates."""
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
    cell, slot, mean, _, interp, ok = lookup_device(table, res, q_rec, q_dir)
    bkey, sub = block_of(cell)
    live = np.flatnonzero(table.key_hi)
    match = (table.key_hi[live][None] == (q_rec[:, None] + 1).astype(np.uint32)) & (
        table.key_lo[live][None] == bkey[:, None])
    want = np.where(match.any(axis=1), live[np.argmax(match, axis=1)], -1)
    found = want >= 0
    found &= table.count[np.maximum(want, 0), sub] > 0
    host_mean = table.sum[want[found], sub[found]] / table.count[want[found], sub[found]][:, None]
    err = float(np.max(np.abs(mean[found] - host_mean) / np.maximum(host_mean, 1e-6),
                       initial=0.0))
    ref, ref_ok = bilinear_reference(table, res, q_rec, q_dir)
    err += float(np.max(np.abs(interp - ref) / np.maximum(ref, 1e-6), initial=0.0))
    return float(np.mean(slot != want)) + float(np.mean(ok != ref_ok)) + err, 1e-5
