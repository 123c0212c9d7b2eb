"""Host ray queries with Embree (through embreex): the oracle and CPU baseline of our traversal.

embreex traces one ray at a time on the calling thread, with tnear fixed at 0. A ray with
``tmin > 0`` is therefore traced from ``o + tmin d`` over ``tmax - tmin`` and its distance shifted
back, which moves the origin by one float rounding.
"""
from __future__ import annotations

import numpy as np

from .rays import Hits, Limit, check_rays


class EmbreeBackend:
    """Closest and any hit on a triangle soup with Embree (robust mode, no backface culling).

    Parameters
    ----------
    tris : array-like of shape (n_tris, 3, 3)
        Triangle vertices; triangle ids in results index this array.
    """

    def __init__(self, tris: np.ndarray):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        tris = np.ascontiguousarray(tris, dtype=np.float32)
        if tris.ndim != 3 or tris.shape[1:] != (3, 3):
            raise ValueError(f"tris must have shape (n_tris, 3, 3), got {tris.shape}")
        self.n_tris = len(tris)
        self._scene = None
        if self.n_tris:
            self._scene = rtcore_scene.EmbreeScene()
            self._mesh = TriangleMesh(self._scene, tris)   # kept: the scene refers to it
            # Commit now so that the first timed query does not pay for Embree's build.
            self._scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32),
                            query="OCCLUDED")

    def _shifted(self, orig, dirs, tmin, tmax):
        n = len(orig)
        lo = np.broadcast_to(tmin, (n,)).astype(np.float32)
        span = (np.broadcast_to(tmax, (n,)) - lo).astype(np.float32)
        start = np.ascontiguousarray(orig + lo[:, None] * dirs, dtype=np.float32)
        return start, lo, span

    def closest_hit(self, orig, dirs, tmin: Limit = 0.0, tmax: Limit = np.inf) -> Hits:
        orig, dirs, tmin, tmax = check_rays(orig, dirs, tmin, tmax)
        n = len(orig)
        if n == 0 or self._scene is None:
            return Hits.misses(n)
        start, lo, span = self._shifted(orig, dirs, tmin, tmax)
        valid = span > 0
        res = self._scene.run(start, dirs, dists=np.maximum(span, 0).copy(), query="INTERSECT",
                              output=1)
        hit = (res["primID"] >= 0) & valid
        return Hits(np.where(hit, res["tfar"] + lo, np.inf).astype(np.float32),
                    np.where(hit, res["primID"], -1).astype(np.int32),
                    np.where(hit, res["u"], 0).astype(np.float32),
                    np.where(hit, res["v"], 0).astype(np.float32))

    def any_hit(self, orig, dirs, tmin: Limit = 0.0, tmax: Limit = np.inf) -> np.ndarray:
        orig, dirs, tmin, tmax = check_rays(orig, dirs, tmin, tmax)
        n = len(orig)
        if n == 0 or self._scene is None:
            return np.zeros(n, bool)
        start, lo, span = self._shifted(orig, dirs, tmin, tmax)
        ids = self._scene.run(start, dirs, dists=np.maximum(span, 0).copy(), query="OCCLUDED")
        return (np.asarray(ids) >= 0) & (span > 0)
