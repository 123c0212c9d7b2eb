"""The explore step of the animation precompute (:mod:`.precompute`): which view samples get full
rows, in two waves, and those rows' tracing.

The first wave is one systematic sample along (frame, Morton order of pixels) with density
proportional to a score that is higher at depth, normal and object discontinuities, on and
around moving objects, and on keyframes. The second samples the same way with the score times
the first wave's variation: how far its nearest rows are from the interpolation of their own
neighbours, so it goes where rows change fast (a thin occluder close to a wall, contact shadows)
and where the reconstruction's prior is poor. The nearest-row features and their
inverse-distance weights are the reconstruction's too.
"""
from __future__ import annotations

import numpy as np

from .entries import FrameBuffers
from .samples import _spread_bits
from .storage import DTIStore


def idw_weights(dist: np.ndarray) -> np.ndarray:
    """Inverse-distance weights (B, k) of each row's k nearest rows, summing to 1 a row."""
    w = 1.0 / np.maximum(dist, 1e-9)
    return w / w.sum(axis=1, keepdims=True)


def morton2(w: int, h: int) -> np.ndarray:
    y, x = np.divmod(np.arange(w * h), w)
    return (_spread_bits(x) | (_spread_bits(y) << 1)).astype(np.int64)


def explore_scores(views: np.ndarray, width: int, height: int, moving: set) -> np.ndarray:
    """Per pixel: 0 where nothing is seen, else 1 + 3 (near a discontinuity) + 2 (on or near a
    moving object)."""
    from scipy.ndimage import binary_dilation

    valid = (views["material"] >= 0).reshape(height, width)
    shape = views["shape"].reshape(height, width)
    n = views["normal"].reshape(height, width, 3)
    d = views["depth"].reshape(height, width)
    edge = np.zeros((height, width), bool)
    for axis in (0, 1):
        sl_a = [slice(None)] * 2
        sl_b = [slice(None)] * 2
        sl_a[axis], sl_b[axis] = slice(1, None), slice(None, -1)
        a, b = tuple(sl_a), tuple(sl_b)
        jump = (shape[a] != shape[b]) | (np.einsum("ijk,ijk->ij", n[a], n[b]) < 0.95) | \
            (np.abs(d[a] - d[b]) > 0.03 * np.maximum(d[a], d[b]))
        edge[a] |= jump
        edge[b] |= jump
    edge = binary_dilation(edge, iterations=1)
    mov = np.isin(shape, list(moving)) if moving else np.zeros_like(valid)
    mov = binary_dilation(mov, iterations=3)
    return (valid * (1.0 + 3.0 * edge + 2.0 * mov)).ravel()


def choose_explored(scores: np.ndarray, budget: int, offset: float) -> np.ndarray:
    """Systematic sample of ``budget`` distinct indices with probability ~ scores (all of them
    when the budget covers every positive score)."""
    live = np.flatnonzero(scores > 0)
    if budget >= len(live):
        return live
    cdf = np.cumsum(scores[live])
    u = (np.arange(budget) + offset) / budget * cdf[-1]
    pick = np.unique(np.searchsorted(cdf, u, side="right").clip(0, len(live) - 1))
    return live[pick]


def row_features(views: np.ndarray, t: float, diag: float, pixel: float) -> np.ndarray:
    """(P, 7) features of view samples for nearest-explored-row lookups: position / diag,
    0.1 normal, and the frame scaled so one frame weighs as much as two pixels."""
    return np.concatenate([views["position"] / diag, 0.1 * views["normal"],
                           np.full((len(views), 1), 2.0 * pixel * t)], axis=1)


def second_wave(store: DTIStore, uframes: list, views: dict, wave1: dict, order: np.ndarray,
                 diag: float, pixel: float, budget: int, seed: int, N: int,
                 nb: int = 4) -> dict:
    """Each frame's explored rows (sorted): the first wave's and ``budget`` minus as many more,
    a systematic sample over (frame, Morton order) as the first, with density ~ score x
    variation. A first-wave row's variation is how far it is from the interpolation of its ``nb``
    nearest first-wave rows (leave-one-out, mean |V - prior| over the gathers: where rows change
    fast, as under a thin occluder close to a wall, the reconstruction's prior is poor); a
    candidate's is interpolated from its nearest first-wave rows the same way."""
    from scipy.spatial import cKDTree

    n1 = int(sum(len(wave1[t]) for t in uframes))
    extra = budget - n1
    if extra <= 0 or n1 <= nb + 1:
        return {t: wave1[t].copy() for t in uframes}
    P = len(views[uframes[0]])
    V1 = np.concatenate([np.unpackbits(store.load_npz(f"wave1_{t:05d}.npz")["V"], axis=1,
                                       count=N) for t in uframes])
    feat = np.concatenate([row_features(views[t][wave1[t]], t, diag, pixel) for t in uframes])
    tree = cKDTree(feat)
    dist, idx = tree.query(feat, k=nb + 1)
    own = idx == np.arange(n1)[:, None]
    own[~own.any(axis=1), -1] = True           # a row whose twin came first: drop the farthest
    dist = dist[~own].reshape(n1, nb)
    idx = idx[~own].reshape(n1, nb)
    w = idw_weights(dist)
    variation = np.empty(n1)
    for b0 in range(0, n1, 2048):
        b = slice(b0, b0 + 2048)
        prior = np.einsum("bq,bqn->bn", w[b].astype(np.float32), V1[idx[b]].astype(np.float32))
        variation[b0:b0 + len(prior)] = np.abs(V1[b] - prior).mean(axis=1)
    scores = store.load("explore_scores.npy").reshape(len(uframes), P)
    density = np.zeros_like(scores, dtype=np.float64)
    for i, t in enumerate(uframes):
        live = np.flatnonzero(scores[i] > 0)
        if len(live) == 0:
            continue
        dq, iq = tree.query(row_features(views[t][order[live]], t, diag, pixel), k=nb)
        wq = idw_weights(dq.reshape(len(live), -1))
        v = (wq * variation[iq.reshape(len(live), -1)]).sum(1)
        density[i, live] = scores[i, live] * v
        taken = np.zeros(P, bool)
        taken[wave1[t]] = True
        density[i, taken[order]] = 0.0
    offset = float(np.random.default_rng([seed, 19]).uniform())
    picked = choose_explored(density.ravel(), extra, offset)
    frame_of, pix = np.divmod(picked, P)
    return {t: np.union1d(wave1[t], order[pix[frame_of == i]]).astype(np.int32)
            for i, t in enumerate(uframes)}


def explore_rows(fbuf: FrameBuffers, rows: np.ndarray) -> tuple:
    """Full rows of a frame: (V uint8 (len(rows), N), rays = live entries traced). Every entry
    is its own work-item, so rows may be computed in any blocks with the same values."""
    G, V = fbuf.rows(rows)
    return V, int(np.count_nonzero(G > 0))
