"""numpy references of ``kernels/relight.cl``, one function a kernel, in float64.

The kernels' tests compare against these; the whole pipeline is also compared against today's
host relighting (:mod:`pyclrender.prt.relight`), of which these are the per-stage pieces.
"""
from __future__ import annotations

import numpy as np

from ..imageio.png import tonemap_srgb
from ..prt.lighting import evaluate_lighting


def mark_visible(hit_tri: np.ndarray, faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """int32 (V,): 1 for the vertices of every triangle some pixel sees."""
    mask = np.zeros(n_vertices, np.int32)
    t = np.asarray(hit_tri)
    mask[np.asarray(faces)[t[t >= 0]].reshape(-1)] = 1
    return mask


def diffuse(transfer: np.ndarray, light: np.ndarray) -> np.ndarray:
    """(V, 3) = T (V, NC) @ l (NC, 3)."""
    return np.asarray(transfer, np.float64) @ np.asarray(light, np.float64)


def glossy(transfer: np.ndarray, bcoef: np.ndarray, mask: np.ndarray,
           light: np.ndarray) -> np.ndarray:
    """(V, 3) = b_v . (M_v l) where mask[v], else 0."""
    c = np.einsum("vij,jc->vic", np.asarray(transfer, np.float64), np.asarray(light, np.float64))
    out = np.einsum("vi,vic->vc", np.asarray(bcoef, np.float64), c)
    return np.where(np.asarray(mask)[:, None] != 0, out, 0.0)


def glossy_fold(transfer: np.ndarray, bcoef: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(V, NC) = M_v^T b_v where mask[v], else 0: glossy(...) == diffuse(glossy_fold(...), l)."""
    t = np.einsum("vij,vi->vj", np.asarray(transfer, np.float64), np.asarray(bcoef, np.float64))
    return np.where(np.asarray(mask)[:, None] != 0, t, 0.0)


def cpca_project(means: np.ndarray, comps: np.ndarray, rows: int,
                 light: np.ndarray) -> np.ndarray:
    """(k, n + 1, rows, 3): the mean's and every component's (rows, NC) matrix applied to l."""
    k, n, d = comps.shape
    basis = np.concatenate([np.asarray(means, np.float64)[:, None], np.asarray(comps, np.float64)],
                           axis=1).reshape(k, n + 1, rows, d // rows)
    return basis @ np.asarray(light, np.float64)


def cpca_combine(labels: np.ndarray, coefs: np.ndarray, proj: np.ndarray) -> np.ndarray:
    """(V, rows, 3) = P[c, 0] + sum_j w_j P[c, j + 1] with c = labels[v]."""
    p = proj[np.asarray(labels)]
    return p[:, 0] + np.einsum("vj,vjrc->vrc", np.asarray(coefs, np.float64), p[:, 1:])


def cpca_diffuse(labels, coefs, proj) -> np.ndarray:
    return cpca_combine(labels, coefs, proj)[:, 0]


def cpca_glossy(labels, coefs, proj, bcoef, mask) -> np.ndarray:
    out = np.einsum("vi,vic->vc", np.asarray(bcoef, np.float64), cpca_combine(labels, coefs, proj))
    return np.where(np.asarray(mask)[:, None] != 0, out, 0.0)


def image(hit_tri: np.ndarray, hit_uv: np.ndarray, dirs: np.ndarray, faces: np.ndarray,
          vrad: np.ndarray, light: np.ndarray, background: bool, exposure: float) -> tuple:
    """(linear RGBA float (P, 4), 8-bit sRGB RGBA (P, 4)) of relight_image."""
    tri = np.asarray(hit_tri)
    hit = tri >= 0
    out = np.zeros((len(tri), 4))
    uv = np.asarray(hit_uv, np.float64)[hit]
    w = np.stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], axis=-1)
    out[hit, :3] = np.einsum("rk,rkc->rc", w, np.asarray(vrad, np.float64)[faces[tri[hit]]])
    out[hit, 3] = 1.0
    if background and (~hit).any():
        out[~hit, :3] = evaluate_lighting(light, np.asarray(dirs, np.float64)[~hit])
    rgba = np.full((len(tri), 4), 255, np.uint8)
    rgba[:, :3] = tonemap_srgb(out[:, :3], exposure)
    return out, rgba
