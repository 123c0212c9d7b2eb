"""Ray queries: the interface every backend implements, input checks, and a brute-force oracle.

A backend answers, for rays ``o + t d`` with ``t`` in the open interval (tmin, tmax):

- ``closest_hit(orig, dirs, tmin=0, tmax=inf) -> Hits`` (distance, original triangle id,
  barycentrics ``u, v`` with ``p = (1 - u - v) v0 + u v1 + v v2``), and
- ``any_hit(orig, dirs, tmin=0, tmax=inf) -> bool array`` (occlusion, for shadow rays).

Both faces of a triangle are hit. :class:`BruteForceBackend` tests every ray against every
triangle in float64 numpy; it is the oracle for small scenes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Union

import numpy as np

Limit = Union[float, np.ndarray]


@dataclass
class Hits:
    """Closest hits of n rays: t (inf on a miss), tri (original id, -1 on a miss), u, v."""

    t: np.ndarray
    tri: np.ndarray
    u: np.ndarray
    v: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.tri >= 0

    def __len__(self) -> int:
        return len(self.t)

    @staticmethod
    def misses(n: int) -> "Hits":
        return Hits(np.full(n, np.inf, np.float32), np.full(n, -1, np.int32),
                    np.zeros(n, np.float32), np.zeros(n, np.float32))


class RayBackend(Protocol):
    """What the device BVH, Embree and the brute force have in common."""

    def closest_hit(self, orig: np.ndarray, dirs: np.ndarray, tmin: Limit = 0.0,
                    tmax: Limit = np.inf) -> Hits: ...

    def any_hit(self, orig: np.ndarray, dirs: np.ndarray, tmin: Limit = 0.0,
                tmax: Limit = np.inf) -> np.ndarray: ...


def check_rays(orig, dirs, tmin: Limit = 0.0, tmax: Limit = np.inf) -> tuple:
    """Validated rays: (orig, dirs) float32 (n, 3) C-contiguous, tmin and tmax float32 of shape
    () or (n,). Raises ValueError naming the parameter at fault."""
    orig = np.ascontiguousarray(orig, dtype=np.float32)
    dirs = np.ascontiguousarray(dirs, dtype=np.float32)
    for name, a in (("orig", orig), ("dirs", dirs)):
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} holds NaN or infinite values")
    if len(orig) != len(dirs):
        raise ValueError(f"orig has {len(orig)} rays but dirs has {len(dirs)}")
    zero = ~np.any(dirs != 0, axis=1)
    if np.any(zero):
        raise ValueError(f"dirs[{int(np.argmax(zero))}] is the zero vector")
    limits = []
    for name, a in (("tmin", tmin), ("tmax", tmax)):
        a = np.asarray(a, dtype=np.float32)
        if a.ndim > 1 or (a.ndim == 1 and len(a) != len(orig)):
            raise ValueError(f"{name} must be a scalar or have shape ({len(orig)},), got {a.shape}")
        if np.any(np.isnan(a)):
            raise ValueError(f"{name} holds NaN")
        limits.append(a)
    return orig, dirs, limits[0], limits[1]


def hit_disagreements(a: Hits, b: Hits, rtol: float = 1e-4, atol: float = 0.0) -> np.ndarray:
    """Mask of rays where two backends differ: hit or miss, triangle id, or t by more than
    ``rtol * |b.t| + atol`` (atol allows for float32 rounding of distances near 0)."""
    both = a.hit & b.hit
    ta = np.where(both, a.t, 0).astype(np.float64)
    tb = np.where(both, b.t, 0).astype(np.float64)
    t_off = np.abs(ta - tb) > rtol * np.abs(tb) + atol
    return (a.hit != b.hit) | (both & ((a.tri != b.tri) | t_off))


class BruteForceBackend:
    """Every ray against every triangle in float64: slow, simple, the oracle for small meshes.

    Parameters
    ----------
    tris : array-like of shape (n_tris, 3, 3)
        Triangle vertices.
    """

    def __init__(self, tris: np.ndarray):
        tris = np.asarray(tris, dtype=np.float64)
        if tris.ndim != 3 or tris.shape[1:] != (3, 3):
            raise ValueError(f"tris must have shape (n_tris, 3, 3), got {tris.shape}")
        self.tris = tris

    def _solve(self, o, d):
        """t, u, v (rays, tris) by Cramer's rule on o + t d = v0 + u e1 + v e2; NaN if parallel."""
        v0 = self.tris[None, :, 0]
        e1 = self.tris[None, :, 1] - v0
        e2 = self.tris[None, :, 2] - v0
        s = o[:, None] - v0
        dd = np.broadcast_to(d[:, None], s.shape)
        p = np.cross(dd, e2)
        det = np.einsum("rtk,rtk->rt", p, e1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(det != 0, 1.0 / det, np.nan)
            q = np.cross(s, e1)
            u = np.einsum("rtk,rtk->rt", p, s) * inv
            v = np.einsum("rtk,rtk->rt", q, dd) * inv
            t = np.einsum("rtk,rtk->rt", q, e2) * inv
        return t, u, v

    def _inside(self, o, d, lo, hi):
        t, u, v = self._solve(o, d)
        ok = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > lo[:, None]) & (t < hi[:, None])
        return np.where(ok, t, np.inf), u, v

    def _chunks(self, n):
        step = max(1, 2_000_000 // max(1, len(self.tris)))
        return range(0, n, step), step

    def closest_hit(self, orig, dirs, tmin: Limit = 0.0, tmax: Limit = np.inf) -> Hits:
        orig, dirs, tmin, tmax = check_rays(orig, dirs, tmin, tmax)
        n = len(orig)
        out = Hits.misses(n)
        if n == 0 or len(self.tris) == 0:
            return out
        lo = np.broadcast_to(tmin, (n,)).astype(np.float64)
        hi = np.broadcast_to(tmax, (n,)).astype(np.float64)
        starts, step = self._chunks(n)
        for s in starts:
            sl = slice(s, s + step)
            t, u, v = self._inside(orig[sl].astype(np.float64), dirs[sl].astype(np.float64),
                                   lo[sl], hi[sl])
            best = np.argmin(t, axis=1)
            rows = np.arange(len(best))
            hit = np.isfinite(t[rows, best])
            out.t[sl] = np.where(hit, t[rows, best], np.inf)
            out.tri[sl] = np.where(hit, best, -1)
            out.u[sl] = np.where(hit, u[rows, best], 0)
            out.v[sl] = np.where(hit, v[rows, best], 0)
        return out

    def any_hit(self, orig, dirs, tmin: Limit = 0.0, tmax: Limit = np.inf) -> np.ndarray:
        return self.closest_hit(orig, dirs, tmin, tmax).hit
