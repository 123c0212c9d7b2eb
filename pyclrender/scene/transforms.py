"""4x4 affine transforms (float64) for shapes, emitters and cameras, composed left to right.

Conventions follow Mitsuba 3 so its XML maps directly: ``rotate`` takes an axis and an angle in
degrees (right-handed), ``look_at`` maps local +z to the viewing direction and local +y to up.
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np


def _vec3(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    return a


def translate(offset: Sequence[float]) -> np.ndarray:
    """Translation by ``offset`` (3,)."""
    m = np.eye(4)
    m[:3, 3] = _vec3(offset, "translate")
    return m


def scale(factor) -> np.ndarray:
    """Scale by a number or per axis (3,); zero factors are refused (they flatten the shape)."""
    f = np.asarray(factor, dtype=np.float64).reshape(-1)
    if f.size == 1:
        f = np.repeat(f, 3)
    f = _vec3(f, "scale")
    if np.any(f == 0):
        raise ValueError(f"scale factors must be non-zero, got {factor!r}")
    return np.diag(np.append(f, 1.0))


def rotate(axis: Sequence[float], angle_deg: float) -> np.ndarray:
    """Right-handed rotation by ``angle_deg`` degrees about ``axis`` (Rodrigues' formula)."""
    a = _vec3(axis, "rotate axis")
    n = np.linalg.norm(a)
    if n == 0:
        raise ValueError(f"rotate axis must be non-zero, got {axis!r}")
    x, y, z = a / n
    t = np.radians(float(angle_deg))
    c, s = np.cos(t), np.sin(t)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    m = np.eye(4)
    m[:3, :3] = c * np.eye(3) + s * k + (1 - c) * np.outer([x, y, z], [x, y, z])
    return m


def look_at(origin: Sequence[float], target: Sequence[float], up: Sequence[float]) -> np.ndarray:
    """Frame at ``origin`` whose +z points at ``target``, +y leaning to ``up`` (Mitsuba's)."""
    o, t, u = _vec3(origin, "origin"), _vec3(target, "target"), _vec3(up, "up")
    d = t - o
    if np.linalg.norm(d) == 0:
        raise ValueError(f"look_at origin and target coincide at {tuple(o)}")
    d /= np.linalg.norm(d)
    left = np.cross(u, d)
    if np.linalg.norm(left) < 1e-12:
        raise ValueError(f"look_at up {tuple(u)} is parallel to the view direction {tuple(d)}")
    left /= np.linalg.norm(left)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, np.cross(d, left), d, o
    return m


def matrix(values: Iterable[float]) -> np.ndarray:
    """A 4x4 matrix from 16 numbers in row-major order (or 9 for the linear part)."""
    v = np.asarray(list(values), dtype=np.float64)
    if v.size == 9:
        m = np.eye(4)
        m[:3, :3] = v.reshape(3, 3)
        v = m.reshape(-1)
    if v.size != 16 or not np.all(np.isfinite(v)):
        raise ValueError(f"matrix needs 16 (or 9) finite numbers, got {v.size}")
    m = v.reshape(4, 4)
    if not np.allclose(m[3], [0, 0, 0, 1]):
        raise ValueError(f"matrix must be affine (last row 0 0 0 1), got {m[3].tolist()}")
    if abs(np.linalg.det(m[:3, :3])) < 1e-300:
        raise ValueError("matrix is singular (it flattens the shape)")
    return m


def compose(*steps: np.ndarray) -> np.ndarray:
    """``steps`` applied in order: the first step acts first (``compose(a, b) = b @ a``)."""
    m = np.eye(4)
    for s in steps:
        m = np.asarray(s, dtype=np.float64) @ m
    return m


def apply_points(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Affine ``m`` applied to points (N, 3)."""
    p = np.asarray(p, dtype=np.float64)
    return p @ m[:3, :3].T + m[:3, 3]


def apply_normals(m: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Normals (N, 3) under ``m``: the inverse transpose, renormalised; zero rows stay zero."""
    out = np.asarray(n, dtype=np.float64) @ np.linalg.inv(m[:3, :3])
    length = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, length, out=np.zeros_like(out), where=length > 0)
