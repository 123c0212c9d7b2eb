"""A relighting session: what does not change while the light moves stays on the device.

Opened once for a transfer (``NAME.prt`` or ``NAME.cpca``) and a camera, it keeps in OpenCL
buffers the mesh, the BVH, the transfer (or the LPCA means, components, labels and coefficients),
the deep framebuffer (per-pixel triangle id and barycentrics from one pass of ``trace_closest``),
the mask of vertices some pixel sees and, for glossy transfer, the per-vertex view-dependent BRDF
coefficients b(wo). A frame then uploads one rotated lighting vector (L**2 x 3 floats), runs two
or three kernels of ``kernels/relight.cl`` and reads back the image. A camera move
(:meth:`RelightSession.set_camera`) re-traces the primary rays and recomputes b(wo) on the device.

Images equal :func:`pyclrender.prt.relight.render_relit` (today's host relighting) to float
precision: the same rays, the same traversal kernel, the same quadrature for b(wo).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

import numpy as np
import pyopencl as cl

from ..accel.bvh import triangle_soup
from ..accel.device_bvh import DeviceBVH
from ..core.launch import global_size, local_size_for
from ..device import Runtime
from ..prt.compressed import CompressedData, load_compressed
from ..prt.lighting import rotation_about_y, sh_rotation_matrix
from ..prt.relight import brdf_quadrature, camera_rays
from ..prt.spec import parse_material
from ..prt.storage import PRTData, load_transfer

LOBES = {"phong": 1, "ward": 2}   # RELIGHT_LOBE_* in relight.cl
LOCAL_SIZE = 64                   # as the traversal kernels: PoCL's own choice is slower


def srgb_thresholds() -> np.ndarray:
    """float32 (255,): the linear value where round(255 * srgb_encode(x)) steps to k = 1..255,
    i.e. the sRGB decoding of (k - 0.5) / 255 (relight_srgb8 in relight.cl)."""
    e = (np.arange(1, 256) - 0.5) / 255.0
    return np.where(e <= 12.92 * 0.0031308, e / 12.92, ((e + 0.055) / 1.055) ** 2.4).astype(
        np.float32)


SRGB_LO_BITS = 0x39000000        # 2**-13 as float32 bits: RELIGHT_SRGB_LO in relight.cl
SRGB_BUCKETS = (0x3F800000 - SRGB_LO_BITS) >> 16   # [2**-13, 1): 13 octaves x 128


def srgb_lut(thr: Optional[np.ndarray] = None) -> tuple:
    """(uint8 (1664,) bucket table, float32 (256,) thresholds padded with +inf) of relight_srgb8:
    the 8-bit value of x in [2**-13, 1) is lut[b] + (x >= thr[lut[b]]), b = (bits(x) - bits(2**-13))
    >> 16, exact because no bucket holds two thresholds (checked here)."""
    thr = srgb_thresholds() if thr is None else thr
    lo = ((np.arange(SRGB_BUCKETS, dtype=np.uint32) << 16) + SRGB_LO_BITS).view(np.float32)
    hi = ((np.arange(1, SRGB_BUCKETS + 1, dtype=np.uint32) << 16) + SRGB_LO_BITS).view(np.float32)
    lut = np.searchsorted(thr, lo, side="right")
    inside = np.searchsorted(thr, hi, side="left") - lut    # thresholds in (lo, hi)
    if not (thr[0] > lo[0] and thr[-1] < 1.0 and inside.max() <= 1):
        raise AssertionError("sRGB bucket table: a bucket holds two thresholds")
    return lut.astype(np.uint8), np.append(thr, np.float32(np.inf)).astype(np.float32)


def srgb8(x: np.ndarray, lut: np.ndarray, thr_padded: np.ndarray) -> np.ndarray:
    """numpy reference of relight_srgb8 (after the NaN/negative clamp): uint8 of float32 x."""
    x = np.asarray(x, np.float32)
    inb = (x >= np.float32(2.0 ** -13)) & (x < 1.0)
    b = np.where(inb, (x.view(np.uint32).astype(np.int64) - SRGB_LO_BITS) >> 16, 0)
    k = lut[b].astype(np.int64)
    k = k + (x >= thr_padded[k])
    return np.where(inb, k, np.where(x >= 1.0, 255, 0)).astype(np.uint8)


@dataclass
class Frame:
    """One relit image: 8-bit sRGB RGBA (H, W, 4), the linear RGBA float (H, W, 4; a = coverage)
    when asked for, and milliseconds spent per stage."""

    rgba: Optional[np.ndarray]
    linear: Optional[np.ndarray]
    timings: dict = field(default_factory=dict)

    def layers(self) -> dict:
        """The layers ``pyclrender relight`` writes: beauty, surface, alpha (H, W, 3) float32."""
        lin = self.linear
        alpha = np.repeat(lin[..., 3:4], 3, axis=-1)
        return {"beauty": lin[..., :3].copy(), "surface": lin[..., :3] * alpha, "alpha": alpha}


class RelightSession:
    """Relight a loaded transfer seen by a camera, frame after frame, on one device.

    Parameters
    ----------
    rt : Runtime
    data : PRTData or CompressedData
        From :func:`~pyclrender.prt.storage.load_transfer` or
        :func:`~pyclrender.prt.compressed.load_compressed`.
    camera : Camera
    background : bool, default=True
        Show the (band-limited) environment where rays escape; black otherwise.
    background_step : int, default=1
        1: the environment's exact SH sum at every escaping pixel. g >= 2: the exact sum on a
        grid of every g-th pixel, bilinear in between (1/g**2 of the work; an approximation
        well below an 8-bit step for g = 4, see the tests); the surface is exact either way.
    fold : bool, default=True
        Glossy transfer matrices: fold b(wo) into them once per camera (t = M^T b, then a frame
        is t . l, as cheap as diffuse) instead of b . (M l) every frame (the same numbers up to
        rounding). False keeps the per-frame product, which reads all of M every frame.
    """

    def __init__(self, rt: Runtime, data: Union[PRTData, CompressedData], camera,
                 background: bool = True, fold: bool = True, background_step: int = 1):
        self.rt, self.data, self.background = rt, data, bool(background)
        self.kernel_ms: Optional[dict] = None   # a dict: per-kernel wall ms (serialises launches)
        if not isinstance(background_step, (int, np.integer)) or not 1 <= background_step <= 64:
            raise ValueError(f"background_step must be an integer 1..64, got {background_step!r}")
        self.background_step = int(background_step)
        self.compressed = isinstance(data, CompressedData)
        self.form = "cpca" if self.compressed else "prt"
        if self.compressed:
            self.kind = data.meta["source"]["type"]
            nc = data.transfer_shape[0]
        else:
            self.kind = data.meta["type"]
            nc = data.transfer.shape[1]
        self.order = int(round(math.sqrt(nc)))
        if self.order * self.order != nc or not 1 <= self.order <= 8:
            raise ValueError(f"transfer of {nc} coefficients a row is not an SH order 1..8")
        self.n_coeffs = nc
        self.defines = (f"RELIGHT_LMAX={self.order - 1}",)
        mesh = data.mesh
        self.mesh = mesh
        self.n_vertices = mesh.n_vertices
        ctx = rt.ctx
        ro = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR

        def upload(a, dtype=np.float32):
            return cl.Buffer(ctx, ro, hostbuf=np.ascontiguousarray(a, dtype).reshape(-1))
        zeros = self._zeros
        t0 = time.perf_counter()
        self.d_faces = upload(mesh.triangles, np.int32)
        self.faces = np.ascontiguousarray(mesh.triangles, np.int32)
        self.bvh = DeviceBVH.from_triangles(rt, triangle_soup(mesh.vertices, mesh.triangles))
        if self.compressed:
            k, n, d = data.components.shape
            self.n_clusters, self.n_components = k, n
            self.rows = d // nc
            self.d_labels = upload(data.labels, np.int32)
            self.d_coefs = upload(data.coefficients)
            self.d_means = upload(data.means)
            self.d_comps = upload(data.components)
            self.d_proj = zeros(4 * 3 * k * (n + 1) * self.rows)
        else:
            self.n_clusters = self.n_components = 0
            self.d_transfer = upload(data.transfer)
        self.d_light = cl.Buffer(ctx, cl.mem_flags.READ_ONLY, 4 * 3 * nc)
        lut, thr = srgb_lut()
        self.d_srgb_lut, self.d_srgb = upload(lut, np.uint8), upload(thr)
        self.d_tmin = upload(np.zeros(1))                 # one ray interval for every ray
        self.d_tmax = upload(np.full(1, np.inf))
        self.d_vrad = zeros(4 * 3 * max(1, self.n_vertices))
        self.d_mask = zeros(4 * max(1, self.n_vertices))
        if self.kind == "glossy":
            spec = data.spec
            self.material, self.albedo, self.specular = spec.material, spec.albedo, spec.specular
            dirs, wts, yq, self.q_nz, self.q_nphi = brdf_quadrature(spec.material, self.order)
            self.n_quadrature = len(wts)
            self.d_qdirs, self.d_qw, self.d_qy = upload(dirs), upload(wts), upload(yq)
            self.d_positions = upload(mesh.vertices)
            self.d_normals = upload(mesh.normals)
            self.d_bcoef = zeros(4 * nc * max(1, self.n_vertices))
        self.fold = bool(fold) and self.kind == "glossy" and not self.compressed
        if self.fold:
            self.d_folded = zeros(4 * nc * max(1, self.n_vertices))
        self.open_seconds = time.perf_counter() - t0
        self.camera = None
        self._pixels = 0
        self.set_camera(camera)

    # -- launching -------------------------------------------------------------------------
    def _zeros(self, nbytes: int):
        """A device buffer the kernels write, created zeroed: Oclgrind reports reads of memory
        reused from freed buffers as uninitialised otherwise, even after a kernel wrote it."""
        return cl.Buffer(self.rt.ctx, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
                         hostbuf=np.zeros(max(1, int(nbytes)), np.uint8))

    def _upload_ro(self, a: np.ndarray, dtype):
        a = np.ascontiguousarray(a, dtype).reshape(-1)
        if a.size == 0:
            a = np.zeros(1, dtype)
        return cl.Buffer(self.rt.ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                         hostbuf=a)

    def _kernel(self, name: str):
        return self.rt.kernel("relight.cl", name, self.defines)

    def _launch(self, knl, n: int, *args) -> None:
        if n == 0:
            return
        limit = knl.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, self.rt.device)
        ls = local_size_for(self.rt, knl, min(LOCAL_SIZE, int(limit)))
        if self.kernel_ms is None:
            knl(self.rt.queue, (global_size(n, ls),), ls, np.uint32(n), *args)
            return
        # profiling (kernel_ms a dict): each launch waited for, wall ms per kernel name
        self.rt.queue.finish()
        t0 = time.perf_counter()
        knl(self.rt.queue, (global_size(n, ls),), ls, np.uint32(n), *args)
        self.rt.queue.finish()
        name = knl.function_name
        self.kernel_ms[name] = self.kernel_ms.get(name, 0.0) + 1e3 * (time.perf_counter() - t0)

    # -- camera ----------------------------------------------------------------------------
    def set_camera(self, camera) -> float:
        """Re-trace the primary rays, mark the visible vertices and (glossy) recompute b(wo) for
        them, all on the device. Returns the seconds it took (to the end of the kernels)."""
        t0 = time.perf_counter()
        q, ctx = self.rt.queue, self.rt.ctx
        orig, dirs = camera_rays(camera)
        n = len(dirs)
        if n != self._pixels:
            zeros = self._zeros
            self.d_orig, self.d_dirs = zeros(12 * n), zeros(12 * n)
            self.d_hit_t, self.d_hit_tri, self.d_hit_uv = zeros(4 * n), zeros(4 * n), zeros(8 * n)
            self.d_linear, self.d_rgba = zeros(16 * n), zeros(4 * n)
            self._pixels = n
        cl.enqueue_copy(q, self.d_orig, orig)
        cl.enqueue_copy(q, self.d_dirs, dirs)
        nv = self.n_vertices
        # copies, not enqueue_fill_buffer: Oclgrind counts filled memory as uninitialised
        cl.enqueue_copy(q, self.d_mask, np.zeros(max(1, nv), np.int32))
        if self.bvh.nodes is None:   # no triangles: every ray escapes
            cl.enqueue_copy(q, self.d_hit_tri, np.full(n, -1, np.int32))
            cl.enqueue_copy(q, self.d_hit_uv, np.zeros(2 * n, np.float32))
        else:
            self._launch(self.rt.kernel("traverse.cl", "trace_closest"), n, self.bvh.nodes,
                         self.bvh.verts, self.bvh.tri_ids, self.d_orig, self.d_dirs, self.d_tmin,
                         self.d_tmax, np.uint32(0), self.d_hit_t, self.d_hit_tri, self.d_hit_uv)
            self._launch(self._kernel("relight_mark_visible"), n, self.d_hit_tri, self.d_faces,
                         self.d_mask)
        # the pixel lists of the two image kernels (once per camera; n int32 read back)
        hit = np.empty(n, np.int32)
        cl.enqueue_copy(q, hit, self.d_hit_tri)
        surf = np.flatnonzero(hit >= 0).astype(np.int32)
        bg = np.flatnonzero(hit < 0).astype(np.int32)
        self.n_surf, self.n_bg = len(surf), len(bg)
        self.d_surf_pix = self._upload_ro(surf, np.int32)
        self.d_bg_pix = self._upload_ro(bg, np.int32)
        # the background's SH basis, plane by plane: of the escaping pixels (exact), or of the
        # grid nodes (background_step >= 2)
        g = self.background_step
        if g > 1:
            w, h = camera.width, camera.height
            xs = np.minimum(np.arange(-(-(w - 1) // g) + 1) * g, w - 1)
            ys = np.minimum(np.arange(-(-(h - 1) // g) + 1) * g, h - 1)
            self.grid = (len(xs), len(ys))
            basis_pix = (ys[:, None] * w + xs[None, :]).reshape(-1).astype(np.int32)
            self.d_basis_pix = self._upload_ro(basis_pix, np.int32)
            self.d_bgrad = self._zeros(12 * len(basis_pix))
        else:
            basis_pix, self.d_basis_pix = bg, self.d_bg_pix
        self.n_basis = len(basis_pix)
        self.d_ybg = self._zeros(4 * self.n_coeffs * self.n_basis if self.background else 4)
        if self.background:
            self._launch(self._kernel("relight_background_basis"), self.n_basis,
                         self.d_basis_pix, self.d_dirs, self.d_ybg)
        if self.kind == "glossy":
            eye = np.asarray(camera.eye, np.float32)
            mat = parse_material(self.material)
            self._launch(self._kernel("relight_brdf_coeffs"), nv, self.d_positions,
                         self.d_normals, self.d_mask, eye[0], eye[1], eye[2], self.d_qdirs,
                         self.d_qw, self.d_qy, np.uint32(self.q_nz), np.uint32(self.q_nphi),
                         np.int32(LOBES[mat["kind"]]), np.float32(mat["param"]),
                         np.float32(self.albedo), np.float32(self.specular), self.d_bcoef)
        if self.fold:
            self._launch(self._kernel("relight_glossy_fold"), nv, self.d_transfer, self.d_bcoef,
                         self.d_mask, self.d_folded)
        q.finish()
        self.camera = camera
        self.camera_seconds = time.perf_counter() - t0
        return self.camera_seconds

    # -- frames ----------------------------------------------------------------------------
    def lighting_for(self, lighting: np.ndarray, rotation_deg: float = 0.0) -> np.ndarray:
        """The transfer's first L**2 coefficients of ``lighting`` turned about +y, float32."""
        light = np.asarray(lighting, np.float64)
        if light.ndim != 2 or light.shape[1] != 3 or len(light) < self.n_coeffs:
            raise ValueError(f"lighting must have shape (>= {self.n_coeffs}, 3), "
                             f"got {light.shape}")
        light = light[:self.n_coeffs]
        if rotation_deg:
            light = self.rotation_about_y(rotation_deg) @ light
        return np.ascontiguousarray(light, np.float32)

    def rotation_about_y(self, degrees: float) -> np.ndarray:
        """(L**2, L**2) SH rotation of the lighting about +y (float64), the same matrix as
        ``sh_rotation_matrix(rotation_about_y(degrees), L)`` from its Fourier series in the angle:
        band l's entries are trigonometric polynomials of degree l, so 2 L - 1 rotations sampled
        once per session give them exactly (to rounding), and a frame costs a few 25x25 sums
        instead of a quadrature (1.4 ms a frame on the host before)."""
        if getattr(self, "_rot_series", None) is None:
            lmax = self.order - 1
            n = 2 * lmax + 1
            a = 2.0 * np.pi * np.arange(n) / n
            d = np.stack([sh_rotation_matrix(rotation_about_y(math.degrees(t)), self.order)
                          for t in a])
            k = np.arange(lmax + 1)[:, None]
            cos_w, sin_w = np.cos(k * a) * 2.0 / n, np.sin(k * a) * 2.0 / n
            cos_w[0] /= 2.0
            self._rot_series = (np.einsum("kj,jab->kab", cos_w, d),
                                np.einsum("kj,jab->kab", sin_w, d))
        c, s = self._rot_series
        t = math.radians(float(degrees))
        k = np.arange(len(c))
        return np.einsum("k,kab->ab", np.cos(k * t), c) + np.einsum("k,kab->ab", np.sin(k * t), s)

    def frame(self, lighting: np.ndarray, rotation_deg: float = 0.0, exposure: float = 0.0,
              rgba: bool = True, linear: bool = False) -> Frame:
        """Relight under SH ``lighting`` (>= L**2, 3) turned by ``rotation_deg`` about +y.

        Returns a :class:`Frame` with the 8-bit image (after 2**exposure) and/or the linear one;
        timings in ms: lighting (rotation and upload), kernels, readback, total.
        """
        if not math.isfinite(exposure):
            raise ValueError(f"exposure must be finite, got {exposure}")
        t0 = time.perf_counter()
        q = self.rt.queue
        light = self.lighting_for(lighting, rotation_deg)
        cl.enqueue_copy(q, self.d_light, light)
        t1 = time.perf_counter()
        nv = self.n_vertices
        if self.compressed:
            k, n, rows = self.n_clusters, self.n_components, self.rows
            self._launch(self._kernel("relight_cpca_project"), k * (n + 1) * rows, np.uint32(n),
                         np.uint32(rows), self.d_means, self.d_comps, self.d_light, self.d_proj)
            if self.kind == "glossy":
                self._launch(self._kernel("relight_cpca_glossy"), nv, np.uint32(n),
                             self.d_labels, self.d_coefs, self.d_proj, self.d_bcoef, self.d_mask,
                             self.d_vrad)
            else:
                self._launch(self._kernel("relight_cpca_diffuse"), nv, np.uint32(n),
                             self.d_labels, self.d_coefs, self.d_proj, self.d_vrad)
        elif self.fold:
            self._launch(self._kernel("relight_diffuse"), nv, self.d_folded, self.d_light,
                         self.d_vrad)
        elif self.kind == "glossy":
            self._launch(self._kernel("relight_glossy"), nv, self.d_transfer, self.d_bcoef,
                         self.d_mask, self.d_light, self.d_vrad)
        else:
            self._launch(self._kernel("relight_diffuse"), nv, self.d_transfer, self.d_light,
                         self.d_vrad)
        scale = np.float32(2.0 ** float(exposure))
        self._launch(self._kernel("relight_image_surface"), self.n_surf, self.d_surf_pix,
                     self.d_hit_tri, self.d_hit_uv, self.d_faces, self.d_vrad, scale,
                     self.d_srgb_lut, self.d_srgb, np.int32(linear), self.d_linear, self.d_rgba)
        if self.background_step > 1 and self.background:
            self._launch(self._kernel("relight_background_nodes"), self.n_basis, self.d_light,
                         self.d_ybg, self.d_bgrad)
            self._launch(self._kernel("relight_image_background_grid"), self.n_bg,
                         self.d_bg_pix, np.uint32(self.camera.width),
                         np.uint32(self.camera.height), np.uint32(self.background_step),
                         np.uint32(self.grid[0]), np.uint32(self.grid[1]), self.d_bgrad, scale,
                         self.d_srgb_lut, self.d_srgb, np.int32(linear), self.d_linear,
                         self.d_rgba)
        else:
            self._launch(self._kernel("relight_image_background"), self.n_bg, self.d_bg_pix,
                         self.d_light, np.int32(self.background), self.d_ybg, scale,
                         self.d_srgb_lut, self.d_srgb, np.int32(linear), self.d_linear,
                         self.d_rgba)
        q.finish()
        t2 = time.perf_counter()
        h, w = self.camera.height, self.camera.width
        out_rgba = out_lin = None
        if rgba:
            out_rgba = np.empty((h, w, 4), np.uint8)
            cl.enqueue_copy(q, out_rgba, self.d_rgba)
        if linear:
            out_lin = np.empty((h, w, 4), np.float32)
            cl.enqueue_copy(q, out_lin, self.d_linear)
        t3 = time.perf_counter()
        ms = {"lighting_ms": 1e3 * (t1 - t0), "kernels_ms": 1e3 * (t2 - t1),
              "readback_ms": 1e3 * (t3 - t2), "total_ms": 1e3 * (t3 - t0)}
        return Frame(out_rgba, out_lin, ms)

    def deep_framebuffer(self) -> tuple:
        """(triangle id (H, W) int32, barycentrics (H, W, 2) float32) read back from the device."""
        h, w = self.camera.height, self.camera.width
        tri = np.empty((h, w), np.int32)
        uv = np.empty((h, w, 2), np.float32)
        cl.enqueue_copy(self.rt.queue, tri, self.d_hit_tri)
        cl.enqueue_copy(self.rt.queue, uv, self.d_hit_uv)
        return tri, uv

    def vertex_values(self, name: str) -> np.ndarray:
        """A per-vertex buffer read back: "radiance" (V, 3), "mask" (V,), "bcoef" (V, L**2),
        "folded" (V, L**2)."""
        nv = self.n_vertices
        buf, shape, dtype = {"radiance": (self.d_vrad, (nv, 3), np.float32),
                             "mask": (self.d_mask, (nv,), np.int32),
                             "bcoef": (getattr(self, "d_bcoef", None), (nv, self.n_coeffs),
                                       np.float32),
                             "folded": (getattr(self, "d_folded", None), (nv, self.n_coeffs),
                                        np.float32)}[name]
        if buf is None:
            raise ValueError(f"{name}: not kept by this session (b(wo): glossy only; folded: "
                             "glossy .prt with fold=True)")
        out = np.empty(shape, dtype)
        cl.enqueue_copy(self.rt.queue, out, buf)
        return out

    def describe(self) -> dict:
        """What a summary, the bench and the viewer print about this session."""
        return {"type": self.kind, "order": self.order, "form": self.form,
                "clusters": self.n_clusters, "components": self.n_components, "fold": self.fold,
                "vertices": self.n_vertices, "device": self.rt.name,
                "width": self.camera.width, "height": self.camera.height}


def load_data(path) -> Union[PRTData, CompressedData]:
    """A ``NAME.cpca`` or ``NAME.prt`` folder, by its suffix (TransferFileError /
    CompressedFileError, both ValueErrors, name the file and what is wrong)."""
    path = Path(path)
    return load_compressed(path) if path.suffix == ".cpca" else load_transfer(path)


def open_session(rt: Runtime, path, camera=None, width: int = 640, height: int = 360,
                 fov: float = 40.0, background: bool = True, fold: bool = True,
                 background_step: int = 1) -> RelightSession:
    """A session on the folder ``path``; without a camera, the mesh framed from +z."""
    from .orbit import framing_camera
    data = load_data(path)
    if camera is None:
        camera = framing_camera(data.mesh.vertices, fov, width, height)
    return RelightSession(rt, data, camera, background, fold, background_step)
