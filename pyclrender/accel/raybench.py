"""``pyclrender bench rays``: rays per second of our OpenCL traversal and of Embree, same rays.

Two kinds of rays over one mesh: coherent pinhole-camera rays framing the mesh, and incoherent
rays leaving random surface points in cosine-distributed directions about the outward normal.
Each is timed as a closest-hit and an any-hit query (tmax infinite). Our times are of the whole
:class:`~pyclrender.accel.device_bvh.DeviceBVH` call, transfers to and from the device included;
Embree (embreex) traces on one host thread. Times are medians over ``repeats`` after one warm-up.
The ray generators double as the test rays of ``tests/test_traverse.py``.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..device import Runtime
from .bvh import build_bvh, triangle_soup
from .device_bvh import DeviceBVH
from .embree import EmbreeBackend

COLUMNS = ("mesh", "kind", "query", "backend", "rays", "seconds", "mrays_per_s")


def load_triangles(mesh_path) -> np.ndarray:
    """Triangle soup (n, 3, 3) float32 of a mesh file, faces in the file's order (trimesh)."""
    import trimesh

    path = Path(mesh_path)
    if not path.is_file():
        raise ValueError(f"mesh_path {str(path)!r} is not a file")
    mesh = trimesh.load(str(path), force="mesh", process=False)
    return triangle_soup(mesh.vertices, mesh.faces)


def _bounds(tris: np.ndarray) -> tuple:
    lo = tris.reshape(-1, 3).min(axis=0).astype(np.float64)
    hi = tris.reshape(-1, 3).max(axis=0).astype(np.float64)
    return lo, hi


def camera_rays(tris: np.ndarray, width: int, height: int, fov_deg: float = 40.0,
                view: tuple = (1.0, 0.6, 1.6)) -> tuple:
    """Pinhole camera rays (origins, unit directions), (width * height, 3) float32, framing the
    mesh's bounding sphere from the direction ``view``, one ray through each pixel centre."""
    lo, hi = _bounds(tris)
    centre, radius = 0.5 * (lo + hi), 0.5 * np.linalg.norm(hi - lo)
    back = np.asarray(view, np.float64) / np.linalg.norm(view)
    half = np.tan(np.radians(fov_deg) / 2)
    eye = centre + back * radius / np.sin(np.radians(fov_deg) / 2)
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    x = (2 * (np.arange(width) + 0.5) / width - 1) * half * width / height
    y = (1 - 2 * (np.arange(height) + 0.5) / height) * half
    xx, yy = np.meshgrid(x, y)
    d = xx.reshape(-1, 1) * right + yy.reshape(-1, 1) * up - back
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.broadcast_to(eye, d.shape).astype(np.float32), d.astype(np.float32)


def box_rays(tris: np.ndarray, n: int, rng: np.random.Generator, aimed: float = 0.5) -> tuple:
    """Origins uniform in the mesh's bounding box grown twofold; directions uniform on the sphere,
    except a fraction ``aimed`` pointed at uniform points of the (ungrown) box, for more hits."""
    lo, hi = _bounds(tris)
    centre, ext = 0.5 * (lo + hi), hi - lo
    orig = centre + rng.uniform(-1, 1, (n, 3)) * ext
    d = rng.normal(size=(n, 3))
    k = int(aimed * n)
    d[:k] = centre + rng.uniform(-0.5, 0.5, (k, 3)) * ext - orig[:k]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return orig.astype(np.float32), d.astype(np.float32)


def surface_rays(tris: np.ndarray, n: int, rng: np.random.Generator) -> tuple:
    """Rays leaving uniformly chosen points of random triangles, cosine-distributed about the
    outward normal (the normal's sign follows the mesh's signed volume, so inverted winding still
    points out), and the tmin (1e-5 of the bounding-box diagonal) that avoids self-hits."""
    tris64 = tris.astype(np.float64)
    e1, e2 = tris64[:, 1] - tris64[:, 0], tris64[:, 2] - tris64[:, 0]
    cross = np.cross(e1, e2)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    signed_volume = np.einsum("ij,ij->", tris64[:, 0], cross) / 6.0
    keep = np.nonzero(area > 0)[0]
    pick = keep[rng.integers(0, len(keep), n)]
    r1, r2 = rng.uniform(size=n), rng.uniform(size=n)
    fold = r1 + r2 > 1
    r1, r2 = np.where(fold, 1 - r1, r1), np.where(fold, 1 - r2, r2)
    orig = tris64[pick, 0] + r1[:, None] * e1[pick] + r2[:, None] * e2[pick]
    normal = cross[pick] / (2 * area[pick, None]) * (1.0 if signed_volume >= 0 else -1.0)
    # Cosine-weighted hemisphere (Malley's method) in a frame about the normal.
    phi, r = 2 * np.pi * rng.uniform(size=n), np.sqrt(rng.uniform(size=n))
    helper = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    tx = np.cross(normal, helper)
    tx /= np.linalg.norm(tx, axis=1, keepdims=True)
    ty = np.cross(normal, tx)
    d = (r * np.cos(phi))[:, None] * tx + (r * np.sin(phi))[:, None] * ty \
        + np.sqrt(np.maximum(0, 1 - r * r))[:, None] * normal
    lo, hi = _bounds(tris)
    tmin = 1e-5 * float(np.linalg.norm(hi - lo))
    return orig.astype(np.float32), d.astype(np.float32), np.float32(tmin)


def _median_seconds(fn: Callable, repeats: int) -> float:
    fn()                                                 # warm-up: kernel build, first touch
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def bench_rays(rt: Runtime, mesh_path, n_rays: int = 1 << 18, repeats: int = 5,
               seed: int = 0) -> list:
    """Time closest and any hit of both backends on camera and surface rays over one mesh.

    Returns
    -------
    list of dict
        One row per (kind, query, backend) with keys ``COLUMNS``: mesh (file stem), kind
        ("camera" or "hemisphere"), query ("closest" or "any"), backend ("opencl" or "embree"),
        rays, seconds (median), mrays_per_s.
    """
    if n_rays < 1:
        raise ValueError(f"n_rays must be at least 1, got {n_rays}")
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    tris = load_triangles(mesh_path)
    ours, embree = DeviceBVH(rt, build_bvh(tris)), EmbreeBackend(tris)
    side = max(1, int(round(np.sqrt(n_rays))))
    o, d = camera_rays(tris, side, side)
    so, sd, stmin = surface_rays(tris, side * side, np.random.default_rng(seed))
    rows = []
    for kind, (orig, dirs, tmin) in (("camera", (o, d, np.float32(0))),
                                     ("hemisphere", (so, sd, stmin))):
        for query in ("closest", "any"):
            for name, backend in (("opencl", ours), ("embree", embree)):
                call = getattr(backend, "closest_hit" if query == "closest" else "any_hit")
                secs = _median_seconds(lambda: call(orig, dirs, tmin), repeats)
                rows.append({"mesh": Path(mesh_path).stem, "kind": kind, "query": query,
                             "backend": name, "rays": len(orig), "seconds": secs,
                             "mrays_per_s": len(orig) / secs / 1e6})
    return rows
