"""Numpy + Embree reference of kernels/prt_transfer.cl: the same directions, independent rays.

Everything here follows the kernel's definitions (see its header) in float64, with Embree
(:class:`~pyclrender.accel.embree.EmbreeBackend`) answering the visibility and closest-hit
queries, so the tests compare our traversal and projection against an independent computation.
Meant for small meshes: it holds every (vertex, direction) pair in memory.
"""
from __future__ import annotations

import numpy as np

from ..core.rng import uniform_numpy
from ..core.sh import sh_eval_numpy


def prt_directions(seed: int, vertex_ids, n_z: int, n_phi: int, pass_index: int = 0) -> np.ndarray:
    """Directions of ``vertex_ids`` in a pass, shape (V, n_z * n_phi, 3), as prt_direction()."""
    n_dirs = n_z * n_phi
    ids = np.asarray(vertex_ids, dtype=np.uint32)
    u = uniform_numpy(seed, ids, (pass_index + 1) * (n_dirs + 1), 2)
    u = u[:, pass_index * (n_dirs + 1):].astype(np.float64)
    rot = u[:, n_dirs, 0]
    k = np.arange(n_dirs)
    kz, kp = k // n_phi, k % n_phi
    z = 1.0 - 2.0 * ((kz + u[:, :n_dirs, 0]) / n_z)
    phi = 2.0 * np.pi * ((kp + u[:, :n_dirs, 1]) / n_phi + rot[:, None])
    s = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=-1)


class ReferenceTransfer:
    """The transfer passes of a mesh in numpy, rays by Embree.

    Parameters
    ----------
    mesh : PRTMesh
    lmax, seed, n_z, n_phi : as the kernels'
    eps : float
        Ray origin offset along the normal (world units), as the kernels'.
    """

    def __init__(self, mesh, lmax: int, seed: int, n_z: int, n_phi: int, eps: float):
        from ..accel.bvh import triangle_soup
        from ..accel.embree import EmbreeBackend

        self.mesh, self.lmax, self.seed = mesh, lmax, seed
        self.n_z, self.n_phi, self.eps = n_z, n_phi, float(eps)
        self.n_dirs = n_z * n_phi
        self.embree = EmbreeBackend(triangle_soup(mesh.vertices, mesh.triangles))
        v = np.arange(mesh.n_vertices)
        self.normals = mesh.normals.astype(np.float64)
        self.origins = (mesh.vertices + np.float32(self.eps) * mesh.normals).astype(np.float32)
        self._v = v

    def _rays(self, pass_index: int):
        d = prt_directions(self.seed, self._v, self.n_z, self.n_phi, pass_index)
        cos = np.einsum("vkc,vc->vk", d, self.normals)
        return d, cos

    def diffuse_direct(self, shadowed: bool, albedo: float) -> np.ndarray:
        d, cos = self._rays(0)
        w = np.where(cos > 0, cos, 0.0)
        if shadowed:
            up = cos > 0
            vi, ki = np.nonzero(up)
            occ = self.embree.any_hit(self.origins[vi], d[vi, ki].astype(np.float32))
            w[vi[occ], ki[occ]] = 0.0
        y = sh_eval_numpy(d.reshape(-1, 3), self.lmax).reshape(d.shape[:2] + (-1,))
        return 4.0 * albedo / self.n_dirs * np.einsum("vk,vki->vi", w, y)

    def hits(self, pass_index: int):
        """(directions, cos, hit code (V, N) as prt_hits, u, v)."""
        d, cos = self._rays(pass_index)
        code = np.full(cos.shape, -2, np.int64)
        u = np.zeros(cos.shape)
        vv = np.zeros(cos.shape)
        vi, ki = np.nonzero(cos > 0)
        h = self.embree.closest_hit(self.origins[vi], d[vi, ki].astype(np.float32))
        code[vi, ki] = h.tri
        u[vi, ki], vv[vi, ki] = h.u, h.v
        return d, cos, code, u, vv

    def _gathered(self, d, code, u, v, prev):
        """prev interpolated at each front-facing hit (V, N, C), zero elsewhere."""
        out = np.zeros(code.shape + (prev.shape[1],))
        vi, ki = np.nonzero(code >= 0)
        tri = self.mesh.triangles[code[vi, ki]]
        w = np.stack([1.0 - u[vi, ki] - v[vi, ki], u[vi, ki], v[vi, ki]], axis=-1)
        n_hit = np.einsum("rk,rkc->rc", w, self.normals[tri])
        front = np.einsum("rc,rc->r", n_hit, d[vi, ki]) < 0
        val = np.einsum("rk,rkc->rc", w, prev[tri])
        out[vi[front], ki[front]] = val[front]
        return out

    def diffuse_bounce(self, prev: np.ndarray, pass_index: int, albedo: float) -> np.ndarray:
        d, cos, code, u, v = self.hits(pass_index)
        g = self._gathered(d, code, u, v, np.asarray(prev, np.float64))
        return 4.0 * albedo / self.n_dirs * np.einsum("vk,vki->vi", np.maximum(cos, 0), g)

    def glossy_direct(self) -> np.ndarray:
        d, cos, code, _, _ = self.hits(0)
        y = sh_eval_numpy(d.reshape(-1, 3), self.lmax).reshape(d.shape[:2] + (-1,))
        vis = (code == -1).astype(np.float64)
        return 4.0 * np.pi / self.n_dirs * np.einsum("vk,vki,vkj->vij", vis, y, y)

    def glossy_bounce(self, prev: np.ndarray, pass_index: int) -> np.ndarray:
        d, cos, code, u, v = self.hits(pass_index)
        g = self._gathered(d, code, u, v, np.asarray(prev, np.float64))
        y = sh_eval_numpy(d.reshape(-1, 3), self.lmax).reshape(d.shape[:2] + (-1,))
        return 4.0 * np.pi / self.n_dirs * np.einsum("vki,vkj->vij", y, g)
