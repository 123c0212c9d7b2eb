"""Distant lighting in SH: lat-long environment maps projected, constant environments, rotation.

The map convention is the path tracer's (:mod:`pyclrender.imageio.latlong`, Mitsuba
3's): texel (row, col) is the direction of ``uv_to_direction((col + 0.5) / W, (row + 0.5) / H)``,
+y up, so PRT relighting and the path tracer see the same light. A lighting vector has shape
(L**2, 3): SH coefficients (index l(l+1)+m, :mod:`pyclrender.core.sh`) of each RGB channel.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..core.sh import sh_eval_numpy, sphere_quadrature
from ..imageio.latlong import texel_solid_angles, uv_to_direction


def texel_directions(h: int, w: int) -> np.ndarray:
    """Unit directions of texel centres, shape (h, w, 3)."""
    return _rows(h, w, 0, h)


def project_envmap(rgb: np.ndarray, order: int, rows_per_chunk: int = 64) -> np.ndarray:
    """SH lighting (order**2, 3) of a lat-long map (H, W, 3): sum of L Y dOmega over texels.

    Each texel counts with its exact solid angle at its centre direction (midpoint rule), in
    float64. A sun of a few texels is kept: its energy goes into every band as it should.
    """
    rgb = np.asarray(rgb, dtype=np.float64)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] < 1 or rgb.shape[1] < 1:
        raise ValueError(f"environment map must have shape (H, W, 3), got {rgb.shape}")
    if not np.all(np.isfinite(rgb)):
        raise ValueError("environment map holds NaN or Inf texels")
    h, w = rgb.shape[:2]
    omega = texel_solid_angles(h, w)
    out = np.zeros((order * order, 3))
    for r0 in range(0, h, rows_per_chunk):
        y = sh_eval_numpy(_rows(h, w, r0, min(h, r0 + rows_per_chunk)).reshape(-1, 3), order - 1)
        rows = slice(r0, r0 + rows_per_chunk)
        wgt = (rgb[rows] * omega[rows, None, None]).reshape(-1, 3)
        out += y.T @ wgt
    return out


def _rows(h: int, w: int, r0: int, r1: int) -> np.ndarray:
    v, u = np.meshgrid((np.arange(r0, r1) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    return uv_to_direction(np.stack([u, v], axis=-1))


def constant_lighting(rgb, order: int) -> np.ndarray:
    """SH of a constant environment: only Y_00, with coefficient L sqrt(4 pi)."""
    out = np.zeros((order * order, 3))
    out[0] = np.asarray(rgb, dtype=np.float64) * math.sqrt(4.0 * math.pi)
    return out


def evaluate_lighting(coeffs: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Radiance (n, 3) of SH lighting (L**2, 3) in unit directions (n, 3)."""
    coeffs = np.asarray(coeffs, dtype=np.float64)
    order = int(round(math.sqrt(len(coeffs))))
    return sh_eval_numpy(dirs, order - 1) @ coeffs


def lighting_to_envmap(coeffs: np.ndarray, h: int, w: int) -> np.ndarray:
    """The band-limited environment of SH lighting as a lat-long map (h, w, 3), float32."""
    return evaluate_lighting(coeffs, texel_directions(h, w).reshape(-1, 3)).reshape(
        h, w, 3).astype(np.float32)


def rotation_about_y(degrees: float) -> np.ndarray:
    """3x3 right-handed rotation about +y (the map's up axis) by ``degrees``."""
    a = math.radians(float(degrees))
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def sh_rotation_matrix(rotation: np.ndarray, order: int) -> np.ndarray:
    """(L**2, L**2) matrix D with coefficients of f(R^-1 w) = D @ coefficients of f(w).

    D_ij = integral Y_i(w) Y_j(R^T w) dw, computed with :func:`sphere_quadrature` of degree
    2 (order - 1): the integrand is a polynomial of that degree, so the rule is exact (up to
    rounding) and D is block diagonal by band and orthogonal.
    """
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-9) or \
            not np.isclose(np.linalg.det(r), 1.0, atol=1e-9):
        raise ValueError(f"rotation must be a 3x3 proper rotation matrix, got {r.tolist()}")
    lmax = order - 1
    dirs, wts = sphere_quadrature(2 * lmax)
    y = sh_eval_numpy(dirs, lmax)
    y_rot = sh_eval_numpy(dirs @ r, lmax)  # rows: R^T w
    return (y * wts[:, None]).T @ y_rot


def rotate_lighting(coeffs: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """SH lighting of the environment turned by ``rotation`` (a light from d now comes from R d)."""
    coeffs = np.asarray(coeffs, dtype=np.float64)
    order = int(round(math.sqrt(len(coeffs))))
    return sh_rotation_matrix(rotation, order) @ coeffs


def parse_environment(text: str, order: int) -> tuple:
    """``constant:R,G,B`` or a map file (.exr / .hdr) -> (SH lighting (L**2, 3), description)."""
    from ..imageio import read_envmap

    text = str(text)
    if text.lower().startswith("constant:"):
        parts = text.split(":", 1)[1].split(",")
        try:
            rgb = [float(p) for p in parts]
        except ValueError:
            rgb = []
        if len(rgb) == 1:
            rgb = rgb * 3
        if len(rgb) != 3 or not all(math.isfinite(x) and x >= 0 for x in rgb):
            raise ValueError(f"--env {text!r}: expected constant:R,G,B with 3 non-negative numbers")
        return constant_lighting(rgb, order), f"constant {rgb}"
    path = Path(text)
    if path.suffix.lower() not in (".exr", ".hdr"):
        raise ValueError(f"--env {text!r}: expected an .exr or .hdr lat-long map, "
                         "or constant:R,G,B")
    if not path.is_file():
        raise FileNotFoundError(f"--env {text}: environment map not found")
    return project_envmap(read_envmap(path), order), str(path)
