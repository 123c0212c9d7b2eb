"""Relighting from transfer: per-vertex exit radiance, and images by primary rays through our BVH.

- Diffuse: exit radiance = transfer vector . lighting (the albedo is inside the transfer).
- Glossy: the matrix gives the transferred incident radiance's SH, c = M l; the exit radiance
  toward the eye is integral f(wi, wo) cos+(wi) L_inc(wi) dwi = b(wo) . c with
  b_i(wo) = integral f cos+ Y_i, computed per vertex by a fixed Gauss-Legendre x uniform sphere
  rule whose degree follows the lobe's width (f = kd/pi + ks lobe: normalized Phong or Ward from
  :mod:`pyclrender.core.brdf`, the view direction from each vertex to the eye).

Images: camera rays follow the path tracer's convention (``camera_vectors``: pixel (x, y), row 0
at the top, d = normalize(forward + sx right + sy up)), are traced by
:class:`~pyclrender.accel.device_bvh.DeviceBVH` (our traversal kernel), and the vertex values are
interpolated with the hit's barycentrics, so a relit image and a path-traced one line up pixel for
pixel.
"""
from __future__ import annotations

import math

import numpy as np

from ..accel.bvh import triangle_soup
from ..accel.device_bvh import DeviceBVH
from ..core.brdf import phong_numpy, ward_numpy
from ..core.frame import frame_numpy
from ..core.sh import sh_eval_numpy, sphere_quadrature
from ..device import Runtime
from ..scene.camera import camera_rays
from .lighting import evaluate_lighting
from .spec import parse_material


def _lighting_for(lighting: np.ndarray, n_coeffs: int) -> np.ndarray:
    light = np.asarray(lighting, dtype=np.float64)
    if light.ndim != 2 or light.shape[1] != 3 or len(light) < n_coeffs:
        raise ValueError(f"lighting must have shape (>= {n_coeffs}, 3), got {light.shape}")
    return light[:n_coeffs]


def diffuse_exit_radiance(transfer: np.ndarray, lighting: np.ndarray) -> np.ndarray:
    """(V, 3) exit radiance of diffuse transfer vectors (V, L**2) under lighting (>= L**2, 3)."""
    t = np.asarray(transfer)
    return np.asarray(t, np.float64) @ _lighting_for(lighting, t.shape[1])


def lobe_quadrature_degree(material: str, order: int) -> int:
    """Degree of the sphere rule for b(wo): about 12 nodes across the lobe's angular width."""
    mat = parse_material(material)
    width = 1.0 / math.sqrt(mat["param"] + 2.0) if mat["kind"] == "phong" else mat["param"]
    return int(min(160, max(4 * order, math.ceil(12.0 / max(width, 1e-3)))))


def glossy_exit_radiance(transfer: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                         eye, lighting: np.ndarray, material: str, albedo: float,
                         specular: float, degree: int = None, chunk: int = 512) -> np.ndarray:
    """(V, 3) exit radiance toward ``eye`` of glossy transfer matrices (V, L**2, L**2)."""
    nv, nc = transfer.shape[0], transfer.shape[1]
    light = _lighting_for(lighting, nc)

    def incident(sl):
        return np.einsum("vij,jc->vic", np.asarray(transfer[sl], np.float64), light)
    return glossy_exit_from_incident(incident, nv, nc, positions, normals, eye, material,
                                     albedo, specular, degree, chunk)


def glossy_exit_from_incident(incident, nv: int, nc: int, positions: np.ndarray,
                              normals: np.ndarray, eye, material: str, albedo: float,
                              specular: float, degree: int = None,
                              chunk: int = 512) -> np.ndarray:
    """(V, 3) exit radiance toward ``eye`` given the transferred incident radiance's SH:
    ``incident(slice)`` returns (vertices in the slice, L**2, 3), i.e. M l per vertex."""
    out = np.empty((nv, 3))
    for s in range(0, nv, chunk):
        sl = slice(s, min(nv, s + chunk))
        bvec = brdf_coefficients(positions[sl], normals[sl], eye, nc, material, albedo, specular,
                                 degree)
        out[sl] = np.einsum("vi,vic->vc", bvec, incident(sl))
    return out


def brdf_quadrature(material: str, order: int, degree: int = None) -> tuple:
    """The sphere rule of b(wo): (dirs (Q, 3), weights (Q,), Y(dirs) (Q, L**2), n_z, n_phi)."""
    if degree is None:
        degree = lobe_quadrature_degree(material, order)
    dirs, wts = sphere_quadrature(degree)
    return dirs, wts, sh_eval_numpy(dirs, order - 1), degree // 2 + 1, degree + 1


def brdf_coefficients(positions: np.ndarray, normals: np.ndarray, eye, nc: int, material: str,
                      albedo: float, specular: float, degree: int = None) -> np.ndarray:
    """(V, L**2) view-dependent BRDF coefficients b_i(wo) = integral f(wi, wo) cos+ Y_i dwi,
    wo from each vertex toward ``eye`` (0 for a vertex seen from behind)."""
    order = int(round(math.sqrt(nc)))
    mat = parse_material(material)
    dirs, wts, yq, _, _ = brdf_quadrature(material, order, degree)
    eye = np.asarray(eye, dtype=np.float64)
    basis = frame_numpy(np.asarray(normals, np.float64))
    wo = eye - np.asarray(positions, np.float64)
    wo /= np.maximum(np.linalg.norm(wo, axis=1, keepdims=True), 1e-30)
    wo_l = np.einsum("vij,vj->vi", basis, wo)
    wi_l = np.einsum("vij,qj->vqi", basis, dirs)
    b, q = wi_l.shape[:2]
    wi_f = wi_l.reshape(-1, 3)
    wo_f = np.repeat(wo_l, q, axis=0)
    if mat["kind"] == "phong":
        lobe = phong_numpy(1.0, mat["param"], wi_f, wo_f)[:, 0]
    else:
        lobe = ward_numpy(1.0, mat["param"], wi_f, wo_f)[:, 0]
    f = (albedo / math.pi + specular * lobe.reshape(b, q))
    f = np.where((wi_l[..., 2] > 0) & (wo_l[:, None, 2] > 0), f * wi_l[..., 2], 0.0)
    return (f * wts) @ yq


def project_lighting_per_cluster(means: np.ndarray, components: np.ndarray,
                                 lighting: np.ndarray, transfer_shape: tuple) -> tuple:
    """LPCA clusters with the lighting applied: what every vertex of a cluster combines.

    Transfer is linear in the lighting, so mu_l + U_l^T c applied to l is (mu_l l) + c . (U_l l).
    Vectors (D = L**2): returns (k, 3) and (k, n, 3) exit radiances. Matrices (D = L**4, rows
    flattened): returns (k, L**2, 3) and (k, n, L**2, 3) transferred-radiance bases.
    """
    nc = transfer_shape[0]
    light = _lighting_for(lighting, nc)
    k, n, _ = components.shape
    mu = np.asarray(means, np.float64).reshape((k,) + tuple(transfer_shape))
    u = np.asarray(components, np.float64).reshape((k, n) + tuple(transfer_shape))
    return mu @ light, u @ light


def compressed_exit_radiance(cdata, lighting: np.ndarray, eye=None) -> np.ndarray:
    """(V, 3) exit radiance of a loaded :class:`~.compressed.CompressedData`, relit from the
    compressed form: lighting projected per cluster, then a weighted sum per vertex."""
    shape = cdata.transfer_shape
    p_mean, p_comp = project_lighting_per_cluster(cdata.means, cdata.components, lighting, shape)
    lab = cdata.labels
    coefs = np.asarray(cdata.coefficients, np.float64)

    def combine(sl):
        return p_mean[lab[sl]] + np.einsum("vl,vl...->v...", coefs[sl], p_comp[lab[sl]])
    if cdata.meta["source"]["type"] == "diffuse":
        return combine(slice(None))
    if eye is None:
        raise ValueError("glossy exit radiance needs the eye position")
    spec = cdata.spec
    return glossy_exit_from_incident(combine, len(lab), shape[0], cdata.mesh.vertices,
                                     cdata.mesh.normals, eye, spec.material, spec.albedo,
                                     spec.specular)


def exit_radiance(data, lighting: np.ndarray, eye=None) -> np.ndarray:
    """(V, 3) exit radiance of a loaded :class:`~.storage.PRTData` (glossy needs ``eye``), or of
    a :class:`~.compressed.CompressedData` (relit from the compressed form)."""
    if hasattr(data, "coefficients"):
        return compressed_exit_radiance(data, lighting, eye)
    meta = data.meta
    if meta["type"] == "diffuse":
        return diffuse_exit_radiance(data.transfer, lighting)
    if eye is None:
        raise ValueError("glossy exit radiance needs the eye position")
    spec = data.spec
    return glossy_exit_radiance(data.transfer, data.mesh.vertices, data.mesh.normals, eye,
                                lighting, spec.material, spec.albedo, spec.specular)


def render_relit(rt: Runtime, data, lighting: np.ndarray, camera, vertex_radiance=None) -> dict:
    """Relit image layers of a :class:`~.storage.PRTData` seen by ``camera``.

    Returns a dict of (H, W, 3) float32 layers: "beauty" (surface, and the SH environment where
    rays escape), "surface" (0 where they escape) and "alpha" (1 on the mesh).
    """
    if vertex_radiance is None:
        vertex_radiance = exit_radiance(data, lighting, camera.eye)
    mesh = data.mesh
    orig, dirs = camera_rays(camera)
    bvh = DeviceBVH.from_triangles(rt, triangle_soup(mesh.vertices, mesh.triangles))
    hits = bvh.closest_hit(orig, dirs)
    hit = hits.tri >= 0
    surface = np.zeros((len(dirs), 3))
    tri = mesh.triangles[hits.tri[hit]]
    u, v = hits.u[hit].astype(np.float64), hits.v[hit].astype(np.float64)
    w = np.stack([1.0 - u - v, u, v], axis=-1)
    surface[hit] = np.einsum("rk,rkc->rc", w, np.asarray(vertex_radiance, np.float64)[tri])
    background = np.zeros_like(surface)
    if (~hit).any():
        background[~hit] = evaluate_lighting(lighting, dirs[~hit].astype(np.float64))
    shape = (camera.height, camera.width, 3)
    alpha = np.repeat(hit.astype(np.float32)[:, None], 3, axis=1)
    return {"beauty": (surface + background).reshape(shape).astype(np.float32),
            "surface": surface.reshape(shape).astype(np.float32),
            "alpha": alpha.reshape(shape)}
