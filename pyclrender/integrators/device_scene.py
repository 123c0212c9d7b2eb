"""A :class:`~pyclrender.scene.Scene` in OpenCL buffers, in the order of ``SCENE_PARAMS``.

Built once per scene and device and shared by every pass and kernel that traces rays: the BVH
(built on the host), leaf-ordered per-triangle material, light and shading normals, the material
table, the light table with its choice CDF, the area lights' triangle CDFs, and the environment
map with its sampling tables.
"""
from __future__ import annotations

import numpy as np
import pyopencl as cl

from ..accel.bvh import build_bvh, triangle_soup
from ..accel.device_bvh import DeviceBVH
from ..device import Runtime
from ..imageio import read_envmap
from ..scene.errors import SceneError
from .envmap_sampling import mean_radiance, sampling_tables

LIGHT_AREA, LIGHT_POINT, LIGHT_SPOT, LIGHT_ENV = 0, 1, 2, 3
_KIND = {"area": LIGHT_AREA, "point": LIGHT_POINT, "spot": LIGHT_SPOT, "environment": LIGHT_ENV}

# Mirrors light_t of kernels/lights.h (80 bytes); tests assert the layout on every device.
LIGHT_DTYPE = np.dtype([("radiance", np.float32, 4), ("position", np.float32, 4),
                        ("direction", np.float32, 4), ("cos_cutoff", np.float32),
                        ("cos_beam", np.float32), ("kind", np.int32), ("first", np.int32),
                        ("count", np.int32), ("area", np.float32), ("pmf", np.float32),
                        ("cdf_first", np.int32)])

# Ray offset per unit of |p|: well above fp32 rounding of hit points (~1e-7 |p|).
RAY_EPS = 2e-5


def _buffer(rt: Runtime, array: np.ndarray) -> cl.Buffer:
    array = np.ascontiguousarray(array)
    if array.nbytes == 0:  # OpenCL has no empty buffers; kernels never read this one
        array = np.zeros(4, dtype=np.uint8)
    return cl.Buffer(rt.ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=array)


class DeviceScene:
    """The scene's geometry, materials and lights on one device."""

    def __init__(self, rt: Runtime, scene, bvh=None):
        if scene.n_triangles == 0:
            raise SceneError(f"scene {scene.name!r} has no triangles to render")
        self.rt, self.scene = rt, scene
        self.bvh = bvh if bvh is not None else build_bvh(triangle_soup(scene.vertices,
                                                                       scene.triangles))
        self.device_bvh = DeviceBVH(rt, self.bvh)
        ids = self.bvh.tri_ids
        leaf_of = np.empty_like(ids)
        leaf_of[ids] = np.arange(len(ids), dtype=ids.dtype)
        self.tri_material = np.asarray(scene.triangle_material, np.int32)[ids]
        self.tri_light = np.asarray(scene.triangle_emitter, np.int32)[ids]
        self.has_normals = scene.normals is not None
        normals = (np.asarray(scene.normals, np.float32)[scene.triangles[ids]]
                   if self.has_normals else np.zeros(0, np.float32))
        self.lights, prims, prim_cdf, self.env = self._lights(scene, leaf_of)
        self.env_light = next((i for i, e in enumerate(scene.emitters)
                               if e.kind == "environment"), -1)
        env_rgb, marginal, conditional, rot = self.env
        self.buffers = [self.device_bvh.nodes, self.device_bvh.verts, _buffer(rt, normals),
                        _buffer(rt, self.tri_material), _buffer(rt, self.tri_light),
                        _buffer(rt, scene.material_records()), _buffer(rt, self.lights),
                        _buffer(rt, self.light_cdf), _buffer(rt, prims), _buffer(rt, prim_cdf),
                        _buffer(rt, env_rgb), _buffer(rt, marginal), _buffer(rt, conditional),
                        _buffer(rt, rot)]

    def _lights(self, scene, leaf_of) -> tuple:
        lights = np.zeros(len(scene.emitters), dtype=LIGHT_DTYPE)
        prims, cdfs, power = [], [], np.zeros(len(scene.emitters))
        areas = scene.triangle_areas()
        lo, hi = scene.bounds()
        radius = 0.5 * float(np.linalg.norm(np.asarray(hi, np.float64) - lo))
        env = (np.zeros(0, np.float32), np.zeros(0, np.float32), np.zeros(0, np.float32),
               np.eye(3, dtype=np.float32).reshape(-1))
        self.env_size = (0, 0)
        n_prims = n_cdf = 0
        for i, e in enumerate(scene.emitters):
            rec = lights[i]
            rec["kind"] = _KIND[e.kind]
            rec["radiance"][:3] = e.radiance
            rec["position"][:3] = e.position
            rec["position"][3] = e.radius   # a sphere light's radius (kernels/lights.h)
            rec["direction"][:3] = e.direction
            if e.kind == "area":
                tris = scene.emitter_triangles(i)
                a = areas[tris]
                total = float(a.sum())
                if not total > 0:
                    raise SceneError(f"area light {i} of scene {scene.name!r} has zero area")
                rec["first"], rec["count"], rec["area"], rec["cdf_first"] = \
                    n_prims, len(tris), total, n_cdf
                prims.append(leaf_of[tris].astype(np.int32))
                cdf = np.concatenate([[0.0], np.cumsum(a)]) / total
                cdf[-1] = 1.0
                cdfs.append(cdf.astype(np.float32))
                n_prims += len(tris)
                n_cdf += len(tris) + 1
                power[i] = np.pi * np.mean(e.radiance) * total
            elif e.kind in ("point", "spot"):
                rec["cos_cutoff"] = np.cos(np.radians(e.cutoff_angle))
                rec["cos_beam"] = np.cos(np.radians(e.beam_width))
                power[i] = e.intensity_power()
            else:
                mean = float(np.mean(e.radiance)) * e.scale
                rgb = np.asarray(e.radiance, np.float32) * e.scale
                if e.filename is not None:
                    try:
                        texels = read_envmap(e.filename).astype(np.float32)
                    except (ValueError, OSError) as exc:  # the readers name the file
                        raise SceneError(f"environment map: {exc}") from None
                    marginal, conditional = sampling_tables(texels)
                    m = np.asarray(e.to_world, np.float64).reshape(4, 4)[:3, :3]
                    world_to_map = np.linalg.inv(m)
                    env = (texels.reshape(-1), marginal, conditional.reshape(-1),
                           world_to_map.astype(np.float32).reshape(-1))
                    self.env_size = texels.shape[1], texels.shape[0]
                    rgb = np.full(3, e.scale, np.float32)
                    mean = mean_radiance(texels) * e.scale
                rec["radiance"][:3] = rgb
                # Power the scene can receive: at most pi L on one side of every surface, and at
                # most pi L over its bounding sphere (4 pi R^2); the sphere alone overstates a
                # flat scene's share many times and starves its other lights.
                power[i] = np.pi * mean * min(4 * np.pi * max(radius, 1e-6) ** 2,
                                              float(areas.sum()))
        total = power.sum()
        # Emitters without power (a light switched off, as the animation reference does with
        # the scene's own) are never chosen: a sample spent on one returns zero.
        lit = power > 0
        uniform = (lit / lit.sum() if lit.any()
                   else np.full(len(power), 1.0 / max(len(power), 1)))
        # A tenth by power, the rest uniform (Mitsuba: all uniform): power alone starves a light
        # whose estimated power is small but which lights what the camera sees. Noise on
        # Veach's MIS scene against Mitsuba's (whole image / plates): half and half 1.33 / -,
        # a quarter 1.16 / 1.34, a tenth 1.08 / 1.24, uniform 1.07 / 1.22.
        pmf = 0.1 * power / total + 0.9 * uniform if total > 0 else uniform
        lights["pmf"] = pmf
        cdf = np.concatenate([[0.0], np.cumsum(pmf)])
        if len(pmf):
            cdf[-1] = 1.0
        self.light_cdf = cdf.astype(np.float32)
        cat = (lambda parts, dt: np.concatenate(parts).astype(dt) if parts else np.zeros(0, dt))
        return lights, cat(prims, np.int32), cat(cdfs, np.float32), env

    def args(self) -> tuple:
        """Kernel arguments matching SCENE_PARAMS in kernels/scene.h."""
        w, h = self.env_size
        return (*self.buffers, np.int32(len(self.lights)), np.int32(self.has_normals),
                np.int32(self.env_light), np.int32(w), np.int32(h), np.float32(RAY_EPS))
