"""What SHRC and SDRC share: a spatial index over record positions, record weights, neighbour
clamping of validity radii, record placement in rounds, lobe widths, and the padded call of the
batched radiance-sampling kernel that fills records.

Everything works on whole arrays (no per-pixel Python loop) and is deterministic for a seed: the
order in which points are handed over (tiles, batches) changes nothing, because every decision is
a function of positions and of seeded per-point priorities, never of processing order.

Weights follow the Tabellion-Lamorlette form of the design notes (``shared/notes/sdrc.md``):
``w_k(p) = max(0, 1 - kappa max(|p - p_k| / R_k, sqrt(1 - n.n_k) / sqrt(1 - cos(normal_deg))))``,
zero at the validity boundary, with records "in front" of p rejected as in Ward's irradiance
caching (the record sees geometry that p does not).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from ..integrators.glossy import radiance_batch
from .ball_pairs import ball_pairs_device


def check_positive(name: str, value, integer: bool = False, allow_none: bool = False):
    """``value`` as a number > 0 (an integer if asked), else a ValueError naming ``name``."""
    if value is None and allow_none:
        return None
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not ok or not np.isfinite(value) or value <= 0 or (integer and int(value) != value):
        kind = "an integer" if integer else "a finite number"
        raise ValueError(f"{name} must be {kind} > 0, got {value!r}")
    return int(value) if integer else float(value)


def trace_padded(dscene, origins, normals, dirs, ids, samples, seed: int, max_depth: int,
                 splits: int = 1, light_samples: int = 1) -> tuple:
    """radiance_batch with the ray count padded to a multiple of 4096 by rays that start outside
    the scene and leave it (one ray each, not counted): PoCL compiles a kernel variant per
    launch shape, and so one shape keeps compilation out of the timings. Returns float64 (L, t)
    and the rays traced."""
    n = len(dirs)
    if n == 0:
        return np.zeros((0, 3)), np.zeros(0), 0
    k = 0 if dscene.rt.oclgrind else -n % 4096  # the simulator compiles once; pads cost there
    bounds = getattr(dscene, "_pad_bounds", None)
    if bounds is None:  # computed once a device scene (it walks every vertex)
        bounds = dscene._pad_bounds = tuple(np.asarray(b, np.float64)
                                            for b in dscene.scene.bounds())
    lo, hi = bounds
    away = np.full((k, 3), 1.0 / np.sqrt(3.0))
    pads = (np.tile(hi + (hi - lo) + 1.0, (k, 1)), away, away, np.zeros(k), np.zeros(k))
    arrays = [np.concatenate([np.asarray(a, np.float64), p])
              for a, p in zip((origins, normals, dirs, ids, samples), pads)]
    L, t, rays = radiance_batch(dscene, *arrays, seed=seed, max_depth=max_depth, splits=splits,
                                light_samples=light_samples)
    return L[:n].astype(np.float64), t[:n].astype(np.float64), rays - k


# Materials whose glossy lobe is wider than this (radians) are treated as diffuse for radii.
_MAX_WIDTH = 1.0


def phong_equivalent_exponent(material) -> float:
    """Exponent of the Phong lobe as wide as ``material``'s glossy lobe (0 for none).

    Phong's lobe is ~exp(-n theta^2 / 2) about the mirror direction; Ward's and GGX's are
    ~exp(-theta_h^2 / alpha^2) in the half vector, and theta ~ 2 theta_h, so n ~ 1 / (2 alpha^2).
    """
    if material.lobe == "phong":
        return float(material.exponent)
    if material.lobe in ("ward", "ggx"):
        return 1.0 / (2.0 * float(material.alpha) ** 2)
    return 0.0


def lobe_width(material) -> float:
    """Angular width sigma_f of the glossy lobe in radians, at most 1 (1 for no lobe)."""
    n = phong_equivalent_exponent(material)
    return _MAX_WIDTH if n <= 1.0 else min(_MAX_WIDTH, 1.0 / np.sqrt(n))


def pixel_footprint(camera, distance: np.ndarray) -> np.ndarray:
    """World-space width of one pixel at ``distance`` along the view (pinhole camera)."""
    return np.asarray(distance, np.float64) * 2.0 * np.tan(np.radians(camera.fov) / 2) / camera.height


def harmonic_mean_distance(t: np.ndarray, axis: int = -1) -> np.ndarray:
    """Harmonic mean of hit distances (misses, t = inf, count as infinitely far)."""
    inv = np.where(np.isfinite(t) & (t > 0), 1.0 / np.maximum(t, 1e-30), 0.0)
    m = inv.mean(axis=axis)
    with np.errstate(divide="ignore"):
        return np.where(m > 0, 1.0 / np.maximum(m, 1e-300), np.inf)


def neighbour_pairs(points: np.ndarray, centres: np.ndarray, max_distance: float,
                    rt=None) -> tuple:
    """All (i, k, |points[i] - centres[k]|) with distance <= max_distance, sorted by (i, k);
    searched on ``rt``'s device when given (:mod:`.ball_pairs`), else with a host kd-tree."""
    if len(points) == 0 or len(centres) == 0 or not max_distance > 0:
        e = np.zeros(0, np.int64)
        return e, e, np.zeros(0)
    if rt is not None:
        return ball_pairs_device(rt, points, centres, np.full(len(centres), float(max_distance)))
    m = cKDTree(points).sparse_distance_matrix(cKDTree(centres), float(max_distance),
                                               output_type="ndarray")
    order = np.lexsort((m["j"], m["i"]))
    return m["i"][order].astype(np.int64), m["j"][order].astype(np.int64), m["v"][order]


def ball_pairs(points: np.ndarray, centres: np.ndarray, radii: np.ndarray, rt=None) -> tuple:
    """All (i, k, |points[i] - centres[k]|) with distance <= radii[k], sorted by (i, k): on
    ``rt``'s device when given (a hashed grid, :mod:`.ball_pairs`), else one host kd-tree radius
    search per centre, so a few large radii do not inflate every search."""
    radii = np.asarray(radii, np.float64)
    e = np.zeros(0, np.int64)
    if len(points) == 0 or len(centres) == 0:
        return e, e, np.zeros(0)
    if rt is not None:
        return ball_pairs_device(rt, points, centres, radii)
    lists = cKDTree(points).query_ball_point(centres, radii, return_sorted=False)
    counts = np.fromiter((len(x) for x in lists), np.int64, len(lists))
    total = int(counts.sum())
    if total == 0:
        return e, e, np.zeros(0)
    i = np.fromiter(itertools.chain.from_iterable(lists), np.int64, total)
    k = np.repeat(np.arange(len(centres)), counts)
    order = np.lexsort((k, i))
    i, k = i[order], k[order]
    return i, k, np.linalg.norm(np.asarray(points)[i] - np.asarray(centres)[k], axis=1)


@dataclass
class WeightRule:
    """Parameters of the record weights (see the module docstring)."""

    kappa: float = 1.0
    normal_deg: float = 10.0
    front_tolerance: float = 0.05  # in radii: how far "in front" a record may lie

    def __post_init__(self):
        if not (np.isfinite(self.kappa) and self.kappa > 0):
            raise ValueError(f"kappa must be finite and > 0, got {self.kappa!r}")
        if not 0 < self.normal_deg < 180:
            raise ValueError(f"normal_deg must lie in (0, 180), got {self.normal_deg!r}")


def record_weights(p, n, pk, nk, rk, rule: WeightRule = WeightRule()) -> np.ndarray:
    """Weights of records (pk, nk, rk) at points (p, n), row by row (arrays of equal length)."""
    p, n, pk, nk = (np.asarray(a, np.float64) for a in (p, n, pk, nk))
    rk = np.asarray(rk, np.float64)
    d = np.linalg.norm(p - pk, axis=1)
    cos = np.clip(np.einsum("ij,ij->i", n, nk), -1.0, 1.0)
    ang = np.sqrt(1.0 - cos) / np.sqrt(1.0 - np.cos(np.radians(rule.normal_deg)))
    w = np.maximum(0.0, 1.0 - rule.kappa * np.maximum(d / rk, ang))
    front = np.einsum("ij,ij->i", p - pk, n + nk) < -rule.front_tolerance * rk
    return np.where(front, 0.0, w)


def contributions(points, normals, rec_pos, rec_nrm, rec_radius,
                  rule: WeightRule = WeightRule(), rt=None) -> tuple:
    """Records with a positive weight at each point: (point index, record index, weight);
    ``rt``: search the pairs on its device."""
    rec_radius = np.asarray(rec_radius, np.float64)
    i, k, _ = ball_pairs(points, rec_pos, rec_radius, rt)
    w = record_weights(np.asarray(points)[i], np.asarray(normals)[i], np.asarray(rec_pos)[k],
                       np.asarray(rec_nrm)[k], rec_radius[k], rule)
    keep = w > 0
    return i[keep], k[keep], w[keep]


def strongest(i: np.ndarray, k: np.ndarray, w: np.ndarray, limit: int) -> tuple:
    """Keep the ``limit`` largest weights of each point (ties: lower record index first)."""
    order = np.lexsort((k, -w, i))
    i, k, w = i[order], k[order], w[order]
    rank = np.arange(len(i)) - np.searchsorted(i, i, side="left")
    keep = rank < limit
    order = np.lexsort((k[keep], i[keep]))
    return i[keep][order], k[keep][order], w[keep][order]


def weight_sums(n_points: int, i: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.bincount(i, weights=w, minlength=n_points)


def clamp_radii(positions: np.ndarray, radii: np.ndarray, max_iter: int = 64,
                rt=None) -> np.ndarray:
    """The largest radii R' <= R with R'_i <= R'_j + |p_i - p_j| for every pair.

    Computed as a parallel (Jacobi) fixed point: every sweep lowers all radii at once from the
    previous sweep's values, so the result is the unique fixed point whatever the record order.
    Only neighbours closer than R_i can lower R_i, so each sweep is one radius search.
    """
    r = np.asarray(radii, np.float64).copy()
    if len(r) < 2:
        return r
    for _ in range(max_iter):
        j, i, d = ball_pairs(positions, positions, r, rt)  # j within R_i of i
        off = i != j
        i, j, d = i[off], j[off], d[off]
        bound = np.full(len(r), np.inf)
        np.minimum.at(bound, i, r[j] + d)
        new = np.minimum(r, bound)
        if np.array_equal(new, r):
            return r
        r = new
    return r


def point_priorities(ids: np.ndarray, seed: int) -> np.ndarray:
    """Seeded pseudo-random priorities keyed by point id (a function of (seed, id) only)."""
    from ..core.rng import uniform_numpy
    u = uniform_numpy(seed, np.asarray(ids, np.uint32), 1, 2)[:, 0, :].astype(np.float64)
    return u[:, 0] + u[:, 1] * 2.0 ** -24  # 48 random bits: ties need equal ids


def select_separated(points: np.ndarray, priority: np.ndarray, separation: np.ndarray,
                     rt=None) -> np.ndarray:
    """A maximal subset with pairwise distances >= min(sep_i, sep_j), as a boolean mask.

    Luby-style parallel rounds: a point joins when its priority beats every undecided point
    within the separation; it and its neighbours are then decided. Deterministic for given
    priorities, independent of point order.
    """
    n = len(points)
    chosen = np.zeros(n, bool)
    if n == 0:
        return chosen
    sep = np.broadcast_to(np.asarray(separation, np.float64), (n,))
    i, j, d = neighbour_pairs(points, points, float(sep.max()), rt)
    keep = (i != j) & (d < np.minimum(sep[i], sep[j]))
    i, j = i[keep], j[keep]
    undecided = np.ones(n, bool)
    while undecided.any():
        live = undecided[i] & undecided[j]
        beaten = np.zeros(n, bool)
        beaten[i[live & (priority[j] > priority[i])]] = True
        new = undecided & ~beaten
        chosen |= new
        undecided &= ~new
        undecided[j[new[i]]] = False
    return chosen


def _cell_winners(points, priority, sep, cand) -> tuple:
    """Thin candidates to the highest priority in each grid cell of side min(sep) / sqrt(3)
    (points sharing a cell are closer than any separation, so at most one of them could be
    chosen): the separated selection then searches far fewer pairs. Depends only on positions
    and priorities."""
    h = float(np.min(sep)) / np.sqrt(3.0)
    if not h > 0 or len(points) < 2:
        return cand, sep
    cell = np.floor(points / h).astype(np.int64)
    order = np.lexsort((-priority, cell[:, 2], cell[:, 1], cell[:, 0]))
    c = cell[order]
    first = np.r_[True, np.any(c[1:] != c[:-1], axis=1)]
    keep = np.sort(order[first])
    return cand[keep], sep[keep]


@dataclass
class Placement:
    """Records placed on a set of points: which points hold records and their radii."""

    point_index: np.ndarray  # (k,) indices into the candidate points
    radius: np.ndarray       # (k,) validity radii after clamping
    rounds: int


def place_records(points: np.ndarray, normals: np.ndarray, ids: np.ndarray,
                  r_min: np.ndarray, r_max: np.ndarray,
                  create: Callable[[np.ndarray], np.ndarray], seed: int = 0,
                  rule: WeightRule = WeightRule(), coverage: float = 0.5,
                  max_rounds: int = 8, rt=None) -> Placement:
    """Place records in rounds until every point has weight sum >= ``coverage``.

    Round r proposes uncovered points at least ``r_max / 2**r`` apart (never closer than
    ``r_min``); ``create(indices)`` seeds those new records (tracing, in one batch) and returns
    their unclamped radii; radii are clamped to [r_min, r_max] at the record and against their
    neighbours (:func:`clamp_radii`). The last round makes every still uncovered point a record,
    so no point is left without one (and repeats while clamping uncovers points).

    Parameters
    ----------
    points, normals : arrays of shape (n, 3)
    ids : array of shape (n,)
        Stable point ids (e.g. pixel indices) for the seeded priorities.
    r_min, r_max : arrays of shape (n,)
        Radius bounds at each point (pixel footprints times constants).
    create : callable
        Seeds records at the given point indices; returns their radii (k,).
    rt : Runtime, optional
        Search neighbours on its device (:mod:`.ball_pairs`) instead of host kd-trees; the
        placement is the same up to fp32 ties at a radius (where weights and bounds are 0).
    """
    if not 0 < coverage <= 1:
        raise ValueError(f"coverage must lie in (0, 1], got {coverage!r}")
    n = len(points)
    idx = np.zeros(0, np.int64)
    raw = np.zeros(0)
    radius = np.zeros(0)
    priority = point_priorities(ids, seed)
    rounds = 0
    while True:
        rounds += 1
        if len(idx):
            i, _, w = contributions(points, normals, points[idx], normals[idx], radius, rule, rt)
            uncovered = weight_sums(n, i, w) < coverage
        else:
            uncovered = np.ones(n, bool)
        uncovered[idx] = False  # a record's own point is always covered (weight 1)
        cand = np.flatnonzero(uncovered)
        if len(cand) == 0:
            rounds -= 1
            break
        if rounds >= max_rounds:
            new = cand
        else:
            sep = np.maximum(r_max[cand] / 2.0 ** rounds, r_min[cand])
            cand, sep = _cell_winners(points[cand], priority[cand], sep, cand)
            new = cand[select_separated(points[cand], priority[cand], sep, rt)]
        r_new = np.asarray(create(new), np.float64)
        idx = np.concatenate([idx, new])
        raw = np.concatenate([raw, np.clip(r_new, r_min[new], r_max[new])])
        radius = clamp_radii(points[idx], raw, rt=rt)
    return Placement(idx, radius, rounds)
