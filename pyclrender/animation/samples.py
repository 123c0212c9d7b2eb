"""View samples (the camera's first hits, a deep framebuffer per frame) and gather samples.

Gather samples are spread by area over every surface, on screen or not, and fixed in object
space (triangle id + barycentrics), so gather j is the same surface point in every frame of a
rigid animation. They are ordered by a space-filling curve: first by the cube-map face of their
normal, then along a Morton curve of their rest position, so that neighbours in space and normal
are neighbours in index (rows of the transfer are then smooth and compress well).
Gathers face their triangle's winding normal (one-sided); scenes for animation relighting wind
their surfaces towards the side that is lit and seen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..accel.bvh import triangle_soup
from ..accel.device_bvh import DeviceBVH
from ..device import Runtime
from ..scene.camera import camera_rays
from .entries import NEAR_FIELD

# One view sample: the deep framebuffer's record. Misses have material -1 and zeros elsewhere.
VIEW_DTYPE = np.dtype([("position", np.float32, 3), ("normal", np.float32, 3),
                       ("geo_normal", np.float32, 3), ("wo", np.float32, 3),
                       ("material", np.int32), ("shape", np.int32), ("depth", np.float32)])


GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
# Recorded in a NAME.dti's parameters (and in bench dti's cache tags): a folder made with another
# sampler is not resumed. It names the gathers and the near-field term their entries carry (the
# patch form factor within NEAR_FIELD A_j, kernels/dti.cl): changing either changes the tensor.
GATHER_SAMPLER = f"fibonacci-lattice+patch{NEAR_FIELD:g}"


@dataclass(frozen=True)
class Gathers:
    """N gather samples in object space: triangle (N,), barycentrics (N, 2), area weight at rest
    (N,), and the ordering key that sorted them."""

    tri: np.ndarray
    bary: np.ndarray
    weight: np.ndarray
    key: np.ndarray

    def __len__(self) -> int:
        return len(self.tri)


def _spread_bits(x: np.ndarray) -> np.ndarray:
    """10-bit integers -> every third bit (for a 30-bit 3-D Morton code)."""
    x = x.astype(np.uint64) & 0x3FF
    x = (x | (x << 16)) & 0x030000FF
    x = (x | (x << 8)) & 0x0300F00F
    x = (x | (x << 4)) & 0x030C30C3
    x = (x | (x << 2)) & 0x09249249
    return x


def order_key(positions: np.ndarray, normals: np.ndarray, lo, hi) -> np.ndarray:
    """Sort key: cube-map face of the normal (6 faces), then a 30-bit Morton code of position."""
    n = np.asarray(normals, np.float64)
    axis = np.argmax(np.abs(n), axis=1)
    face = 2 * axis + (n[np.arange(len(n)), axis] < 0)
    span = np.maximum(np.asarray(hi, np.float64) - lo, 1e-12)
    q = np.clip(((positions - lo) / span * 1023.0).round(), 0, 1023).astype(np.uint64)
    morton = _spread_bits(q[:, 0]) | (_spread_bits(q[:, 1]) << 1) | (_spread_bits(q[:, 2]) << 2)
    return (face.astype(np.uint64) << np.uint64(30)) | morton


def triangle_normals(vertices: np.ndarray, triangles: np.ndarray) -> tuple:
    """(unit winding normals (T, 3), areas (T,)) in float64."""
    v = vertices.astype(np.float64)[triangles]
    c = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    length = np.linalg.norm(c, axis=1)
    return c / np.maximum(length, 1e-300)[:, None], 0.5 * length


def gather_samples(scene, n: int, seed: int = 0) -> Gathers:
    """``n`` gathers stratified by area over the scene's triangles at rest (frame-independent)."""
    if n < 1:
        raise ValueError(f"the number of gathers must be >= 1, got {n}")
    rng = np.random.default_rng([int(seed), 0x6A7E])
    normals, areas = triangle_normals(scene.vertices, scene.triangles)
    cdf = np.cumsum(areas)
    total = float(cdf[-1])
    # A randomly shifted 2-D Fibonacci lattice over (area along the triangle list, [0, 1)): the
    # first coordinate picks the triangle and, by its place inside the triangle's share, the
    # first warp coordinate; the second is the golden-ratio sequence. Inside a large triangle
    # (a Cornell wall is two) the gathers are then evenly spread, not i.i.d. uniform: each acts
    # as a virtual point light, and clumps and holes were half the gather discretisation's
    # variance (cornell-animated, 512 gathers: the relit indirect's rms spread across gather
    # sets 11-37 % i.i.d., 5-19 % lattice).
    i = np.arange(n)
    u = (i + rng.uniform()) / n * total
    tri = np.minimum(np.searchsorted(cdf, u, side="right"), len(areas) - 1).astype(np.int32)
    r1 = np.clip((u - (cdf[tri] - areas[tri])) / np.maximum(areas[tri], 1e-300), 0.0, 1.0)
    r2 = (i * GOLDEN + rng.uniform()) % 1.0
    s = np.sqrt(r1)
    bary = np.stack([s * (1 - r2), s * r2], axis=1)         # area-preserving square -> triangle
    weight = np.full(n, total / n)
    pos = points_on(scene.vertices, scene.triangles, tri, bary)
    lo, hi = scene.bounds()
    key = order_key(pos, normals[tri], lo, hi)
    order = np.argsort(key, kind="stable")
    return Gathers(tri[order], bary[order].astype(np.float32), weight[order], key[order])


def points_on(vertices, triangles, tri, bary) -> np.ndarray:
    """Points (N, 3) float64 at barycentrics (u, v) of triangles ``tri``."""
    v = vertices.astype(np.float64)[triangles[tri]]
    u, w = bary[:, :1].astype(np.float64), bary[:, 1:].astype(np.float64)
    return (1 - u - w) * v[:, 0] + u * v[:, 1] + w * v[:, 2]


def gather_frame(frame_scene, rest_scene, g: Gathers) -> dict:
    """Gathers in one frame: position, winding normal, area weight (scaled with the triangle),
    albedo (N, 3) float32, material index."""
    normals, areas = triangle_normals(frame_scene.vertices, frame_scene.triangles)
    _, rest = triangle_normals(rest_scene.vertices, rest_scene.triangles)
    pos = points_on(frame_scene.vertices, frame_scene.triangles, g.tri, g.bary)
    weight = g.weight * areas[g.tri] / np.maximum(rest[g.tri], 1e-300)
    kd = np.array([m.diffuse for m in frame_scene.materials], np.float64)
    mat = frame_scene.triangle_material[g.tri].astype(np.int32)
    return {"position": pos.astype(np.float32), "normal": normals[g.tri].astype(np.float32),
            "weight": weight.astype(np.float32), "albedo": kd[mat].astype(np.float32),
            "material": mat}


def shape_of_triangle(scene) -> np.ndarray:
    out = np.empty(scene.n_triangles, np.int32)
    for i, s in enumerate(scene.shapes):
        out[s.triangles] = i
    return out


def view_samples(rt: Runtime, frame_scene, bvh: DeviceBVH = None) -> np.ndarray:
    """The deep framebuffer of one frame: VIEW_DTYPE (H * W,), row-major, from pixel-centre rays
    traced by our traversal kernel."""
    if bvh is None:
        bvh = DeviceBVH.from_triangles(rt, triangle_soup(frame_scene.vertices,
                                                         frame_scene.triangles))
    orig, dirs = camera_rays(frame_scene.camera)
    hits = bvh.closest_hit(orig, dirs)
    out = np.zeros(len(orig), VIEW_DTYPE)
    out["material"] = -1
    out["shape"] = -1
    h = hits.hit
    tri = hits.tri[h]
    bary = np.stack([hits.u[h], hits.v[h]], axis=1)
    pos = points_on(frame_scene.vertices, frame_scene.triangles, tri, bary)
    ng, _ = triangle_normals(frame_scene.vertices, frame_scene.triangles)
    ng = ng[tri]
    d = dirs[h].astype(np.float64)
    ng *= np.where(np.einsum("ij,ij->i", ng, d) > 0, -1.0, 1.0)[:, None]   # face the eye
    ns = ng
    if frame_scene.normals is not None:
        vn = frame_scene.normals.astype(np.float64)[frame_scene.triangles[tri]]
        u, w = bary[:, :1].astype(np.float64), bary[:, 1:].astype(np.float64)
        n = (1 - u - w) * vn[:, 0] + u * vn[:, 1] + w * vn[:, 2]
        length = np.linalg.norm(n, axis=1)
        ok = length > 0
        n = np.where(ok[:, None], n / np.maximum(length, 1e-300)[:, None], ng)
        n *= np.where(np.einsum("ij,ij->i", n, ng) < 0, -1.0, 1.0)[:, None]
        ns = n
    out["position"][h] = pos
    out["normal"][h] = ns
    out["geo_normal"][h] = ng
    out["wo"][h] = -d
    out["material"][h] = frame_scene.triangle_material[tri]
    out["shape"][h] = shape_of_triangle(frame_scene)[tri]
    out["depth"][h] = hits.t[h]
    return out
