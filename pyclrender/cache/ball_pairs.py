"""Point-centre pairs within each centre's radius on the device (``kernels/ball_pairs.cl``):
the neighbour search of record placement (weights, neighbour clamping of radii, separation),
which on the host (cKDTree) cost most of SDRC's placement (chess at 512 px, cache forced:
9 of 11.7 s).

The host builds a hashed uniform grid over the centres with one sort (cell side twice the
largest radius, cells from the same fp32 operations as the kernel); the kernels count, then write, the
centres within reach of each point; the host sorts the pairs by (point, centre). The result is a
function of the inputs only (not of batch or work-group size), and equals a brute-force search
up to fp32 rounding of distances that equal a radius to within ~1e-6 (where every caller's
weight or bound is 0 anyway).
"""
from __future__ import annotations

import numpy as np
import pyopencl as cl

_QUANTUM = 4096  # global sizes rounded up to it: PoCL compiles a variant per shape
_MAX_CELL = 1 << 30
_LEVELS = 12  # radius groups: radii below 2**-12 of the largest share the smallest group


def grid_hash(x, y, z) -> np.ndarray:
    """``grid_hash`` of ``kernels/ball_pairs.cl`` in uint32 numpy arithmetic (wrapping as C)."""
    u = [np.asarray(a).astype(np.int64).astype(np.uint32) for a in (x, y, z)]
    with np.errstate(over="ignore"):
        h = (u[0] * np.uint32(0x8DA6B343)) ^ (u[1] * np.uint32(0xD8163841)) \
            ^ (u[2] * np.uint32(0xCB1AB31F))
        h ^= h >> np.uint32(16)
        h *= np.uint32(0x85EBCA6B)
        h ^= h >> np.uint32(13)
        h *= np.uint32(0xC2B2AE35)
        h ^= h >> np.uint32(16)
    return h


def _launch(n: int) -> int:
    return max(_QUANTUM, (n + _QUANTUM - 1) // _QUANTUM * _QUANTUM)


def ball_pairs_device(rt, points: np.ndarray, centres: np.ndarray, radii) -> tuple:
    """All (i, k, |points[i] - centres[k]|) with distance <= radii[k], sorted by (i, k), like
    :func:`pyclrender.cache.records.ball_pairs` (distances in float64 from the inputs).

    Centres are grouped by radius in factors of two (one grid a group, its cell side the
    group's largest radius), so that a few large radii do not make every cell crowded: record
    radii span 0.5 to 16 pixel footprints."""
    points = np.asarray(points, np.float64).reshape(-1, 3)
    centres = np.asarray(centres, np.float64).reshape(-1, 3)
    radii = np.broadcast_to(np.asarray(radii, np.float64), (len(centres),))
    e = np.zeros(0, np.int64)
    n, m = len(points), len(centres)
    if n == 0 or m == 0:
        return e, e, np.zeros(0)
    if not np.all(np.isfinite(radii)) or radii.min() < 0:
        raise ValueError("radii must be finite and >= 0")
    p32 = np.ascontiguousarray(points, np.float32)
    d_pts = cl.Buffer(rt.ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=p32)
    top = float(radii.max())
    level = np.zeros(m, np.int64) if top <= 0 else np.floor(
        np.log2(top / np.maximum(radii, top * 2.0 ** -_LEVELS))).astype(np.int64)
    ii, kk = [], []
    for lv in np.unique(level):  # a loop over radius groups (at most _LEVELS + 1)
        sub = np.flatnonzero(level == lv)
        # the group's radii lie in (top 2^-(lv+1), top 2^-lv] (zeros in the last group)
        i, q = _search(rt, p32, d_pts, centres[sub], radii[sub],
                       top * 2.0 ** -float(lv) if top > 0 else 1.0)
        ii.append(i)
        kk.append(sub[q])
    i, k = np.concatenate(ii), np.concatenate(kk)
    if len(i) == 0:
        return e, e, np.zeros(0)
    srt = np.lexsort((k, i))
    i, k = i[srt], k[srt]
    return i, k, np.linalg.norm(points[i] - centres[k], axis=1)


def _search(rt, p32: np.ndarray, d_pts, centres: np.ndarray, radii: np.ndarray,
            bound: float) -> tuple:
    """One grid over ``centres`` (radii <= ``bound``): (point index, centre index) of every
    pair, unsorted."""
    n, m = len(p32), len(centres)
    e = np.zeros(0, np.int64)
    h = max(2.0 * max(float(radii.max()), bound) * (1.0 + 1e-4), 1e-30)  # 2 x 2 x 2 cells
    inv_h = np.float32(1.0 / h)
    if not np.isfinite(inv_h):
        inv_h = np.float32(1e30)
    c32 = np.ascontiguousarray(centres, np.float32)
    cell = np.floor(c32 * inv_h)
    reach = max(np.abs(cell).max(), np.abs(np.floor(p32 * inv_h)).max())
    if not reach < _MAX_CELL:
        raise ValueError(f"grid too fine for the scene's extent (cell side {h:g})")
    cell = cell.astype(np.int32)
    slots = 1 << max(4, int(np.ceil(np.log2(2 * m))))
    slot = grid_hash(cell[:, 0], cell[:, 1], cell[:, 2]) & np.uint32(slots - 1)
    order = np.argsort(slot, kind="stable")
    start = np.searchsorted(slot[order], np.arange(slots + 1)).astype(np.int32)
    mf = cl.mem_flags

    def buf(a):
        return cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a))

    grid = (buf(c32[order]), buf(radii[order].astype(np.float32)), buf(cell[order]), buf(start),
            np.uint32(slots - 1), inv_h)
    d_count = cl.Buffer(rt.ctx, mf.READ_WRITE, 4 * n)
    rt.kernel("ball_pairs.cl", "ball_count")(rt.queue, (_launch(n),), None, np.int32(n), d_pts,
                                              *grid, d_count)
    count = np.empty(n, np.int32)
    cl.enqueue_copy(rt.queue, count, d_count)
    total = int(count.sum(dtype=np.int64))
    if total == 0:
        return e, e
    if total >= 1 << 31:
        raise ValueError(f"{total} point-centre pairs: too many for one search")
    offset = (np.cumsum(count, dtype=np.int64) - count).astype(np.int32)
    d_out = cl.Buffer(rt.ctx, mf.WRITE_ONLY, 4 * total)
    rt.kernel("ball_pairs.cl", "ball_fill")(rt.queue, (_launch(n),), None, np.int32(n), d_pts,
                                             *grid, buf(offset), d_out)
    q = np.empty(total, np.int32)
    cl.enqueue_copy(rt.queue, q, d_out)
    return np.repeat(np.arange(n, dtype=np.int64), count), order[q].astype(np.int64)


from ..selfcheck import check  # noqa: E402  (the selfcheck registry)


@check("sdrc: placement's grid neighbour search vs brute force")
def _selfcheck(rt) -> tuple:
    """Pairs within radii spread over five octaves (some centres on points, some radii 0) against
    every distance computed on the host; error: the number of pairs found by one side only whose
    distance is not within fp32 rounding of the radius, plus the largest distance error."""
    rng = np.random.default_rng(3)
    n, m = (40, 25) if rt.oclgrind else (3000, 900)
    points = rng.uniform(-1, 1, (n, 3))
    centres = np.concatenate([rng.uniform(-1, 1, (m - 5, 3)), points[:5]])
    radii = 0.3 * np.exp(rng.uniform(np.log(1 / 40), 0, m))
    radii[:3] = 0.0
    i, k, dist = ball_pairs_device(rt, points, centres, radii)
    d = np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2)
    near = np.abs(d - radii[None, :]) <= 1e-5 * (1 + radii[None, :])
    want = set(zip(*map(np.ndarray.tolist, np.nonzero(d <= radii[None, :]))))
    wrong = sum(1 for a, b in want ^ set(zip(i.tolist(), k.tolist())) if not near[a, b])
    return wrong + float(np.max(np.abs(dist - d[i, k]), initial=0.0)), 1e-5
