"""Host driver of kernels/prt_transfer.cl: passes, batches from device limits, a budget check.

A precomputation is a list of passes over all vertices, each in batches of vertices:

- diffuse: ``d0`` the direct transfer vector (shadowed or not), then ``d1 .. dB`` one bounce each,
  gathered from the previous bounce's values at the hits; the result is ``d0 + ... + dB``;
- glossy: ``d0 .. d(B-1)`` (diffuse bounces of the interreflecting diffuse part, albedo kd), then
  ``transfer``, per batch the shadowed matrix plus one bounce matrix per ``d(b-1)``. Interreflected
  light in the matrices is what the mesh's diffuse part scatters (glossy-to-glossy paths are left
  out).

Every vertex's values depend only on (seed, vertex, pass), so results do not depend on the batch or
work-group size, and a run stopped after any batch can go on from there (:mod:`.storage`).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, Iterator, Optional, Protocol, Sequence

import numpy as np
import pyopencl as cl

from ..accel.bvh import build_bvh, triangle_soup
from ..accel.device_bvh import DeviceBVH
from ..core.launch import global_size, local_size_for
from ..core.rng import split_seed
from ..device import Runtime
from ..selfcheck import check
from .mesh import PRTMesh
from .spec import TransferSpec

KERNELS = "prt_transfer.cl"
MAX_RAYS_PER_LAUNCH = 1 << 22  # keeps launches short (GPU watchdogs) and progress fine-grained
DEFAULT_LOCAL_SIZE = 64


class TransferTooLarge(ValueError):
    """The result or the device buffers would not fit the disk, the memory budget or the device."""


def pass_names(spec: TransferSpec) -> list:
    """Names of the arrays computed, in order; the last one (or the sum of the ``d`` passes for
    diffuse) is the result."""
    if spec.kind == "diffuse":
        return [f"d{b}" for b in range(spec.bounces + 1)]
    return [f"d{b}" for b in range(spec.bounces)] + ["transfer"]


def array_shapes(spec: TransferSpec, n_vertices: int) -> Dict[str, tuple]:
    """Shape of every array a run writes (passes and the result)."""
    nc = spec.n_coeffs
    shapes = {name: (n_vertices, nc) for name in pass_names(spec) if name != "transfer"}
    shapes["transfer"] = (n_vertices,) + spec.result_shape_per_vertex
    return shapes


def result_bytes(spec: TransferSpec, n_vertices: int) -> int:
    """Bytes of the float32 result array alone."""
    return 4 * int(np.prod(array_shapes(spec, n_vertices)["transfer"], dtype=np.int64))


def total_bytes(spec: TransferSpec, n_vertices: int) -> int:
    """Bytes of every array a run writes (the result and the per-pass arrays)."""
    return sum(4 * int(np.prod(s, dtype=np.int64)) for s in array_shapes(spec, n_vertices).values())


def available_memory() -> int:
    """Bytes of memory available now (Linux MemAvailable), else half the physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2


def check_budget(spec: TransferSpec, n_vertices: int, budget: int, where: str) -> int:
    """Refuse a run whose arrays exceed ``budget`` bytes; returns the bytes needed."""
    need = total_bytes(spec, n_vertices)
    if need > budget:
        shape = array_shapes(spec, n_vertices)["transfer"]
        raise TransferTooLarge(
            f"{spec.kind} transfer of order {spec.order} for {n_vertices:,} vertices needs "
            f"{need / 2**20:,.1f} MiB (result {shape} float32 plus per-pass arrays) but {where} "
            f"has {budget / 2**20:,.1f} MiB; lower --order or use a smaller mesh")
    return need


def _per_vertex_device_bytes(spec: TransferSpec) -> tuple:
    """(bytes a vertex of a batch needs on the device, the largest single buffer's share)."""
    nc = spec.n_coeffs
    out = 4 * int(np.prod(spec.result_shape_per_vertex))
    return out + nc * 4 + 4, out


def batch_vertices_for(rt: Runtime, spec: TransferSpec, n_vertices: int) -> int:
    """Vertices a batch: the device's allocation limit, a quarter of its memory, and a cap on
    the work a launch (rays, times rows for matrices)."""
    per, largest = _per_vertex_device_bytes(spec)
    by_alloc = int(rt.device.max_mem_alloc_size) // largest
    by_mem = int(rt.device.global_mem_size) // 4 // per
    work = spec.n_dirs * (spec.n_coeffs if spec.kind == "glossy" else 1)
    by_rays = MAX_RAYS_PER_LAUNCH // work
    return int(max(1, min(by_alloc, by_mem, by_rays, max(1, n_vertices))))


@dataclass
class RunStats:
    """Seconds a pass and rays traced, filled in while running."""

    seconds: Dict[str, float] = field(default_factory=dict)
    rays: int = 0


class TransferRunner:
    """Runs the passes of one spec on one mesh and device, into arrays the caller provides.

    Parameters
    ----------
    rt : Runtime, or None for a driver whose blocks an executor computes elsewhere
    mesh : PRTMesh
    spec : TransferSpec
    batch_vertices : int, optional
        Vertices a launch; default from the device's limits (:func:`batch_vertices_for`).
    local_size : int, optional
        Work-group size; results do not depend on it.
    """

    def __init__(self, rt: Runtime, mesh: PRTMesh, spec: TransferSpec,
                 batch_vertices: Optional[int] = None, local_size: Optional[int] = None):
        self.rt, self.mesh, self.spec = rt, mesh, spec
        nv = mesh.n_vertices
        if batch_vertices is None:
            if rt is None:
                raise ValueError("batch_vertices is needed without a device (rt=None)")
            batch_vertices = batch_vertices_for(rt, spec, nv)
        if isinstance(batch_vertices, bool) or int(batch_vertices) != batch_vertices or \
                batch_vertices < 1:
            raise ValueError(f"batch_vertices must be a positive integer, got {batch_vertices!r}")
        self.batch = int(batch_vertices)
        self.local_size = local_size
        fixed = nv * (12 + 12 + 4 * spec.n_coeffs * max(1, spec.bounces)) + len(mesh.triangles) * 60
        if rt is not None and fixed > int(rt.device.global_mem_size) // 2:
            raise TransferTooLarge(f"mesh buffers need {fixed / 2**20:.1f} MiB, more than half of "
                                   f"{rt.name}'s memory")
        self.eps = np.float32(spec.offset * max(mesh.scale(), 1e-30))
        self.seed_lo, self.seed_hi = (np.uint32(x) for x in split_seed(spec.seed))
        n_z, n_phi = spec.strata
        self.n_z, self.n_phi = np.uint32(n_z), np.uint32(n_phi)
        self.defines = (f"PRT_LMAX={spec.lmax}",)
        self._bvh = None
        self._bufs: dict = {}
        self._prev_key = None
        self._d_prevs: list = []
        self.stats = RunStats()

    # -- device resources, made on first use ------------------------------------------------
    def _buffers(self) -> dict:
        if not self._bufs:
            mf = cl.mem_flags
            ro = mf.READ_ONLY | mf.COPY_HOST_PTR
            ctx = self.rt.ctx
            m = self.mesh
            self._bvh = DeviceBVH(self.rt, build_bvh(triangle_soup(m.vertices, m.triangles)))
            self._bufs = {
                "pos": cl.Buffer(ctx, ro, hostbuf=np.ascontiguousarray(m.vertices, np.float32)),
                "nrm": cl.Buffer(ctx, ro, hostbuf=np.ascontiguousarray(m.normals, np.float32)),
                "faces": cl.Buffer(ctx, ro, hostbuf=np.ascontiguousarray(m.triangles, np.int32)),
            }
        return self._bufs

    def _knl(self, name: str):
        return self.rt.kernel(KERNELS, name, self.defines)

    def _launch(self, knl, n: int, *args) -> None:
        limit = knl.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, self.rt.device)
        want = self.local_size if self.local_size is not None else min(DEFAULT_LOCAL_SIZE, limit)
        ls = local_size_for(self.rt, knl, want)
        knl(self.rt.queue, (global_size(n, ls),), ls, np.uint32(n), *args)

    def prepare(self) -> None:
        """Build the BVH, upload the mesh and build the programs (what a timing leaves out)."""
        self._allocate()
        for name in ("prt_diffuse_direct", "prt_diffuse_bounce", "prt_glossy"):
            self._knl(name)

    def _allocate(self) -> None:
        """Every buffer of the run, at its largest size, before the first launch."""
        self.rt.queue.finish()  # let releases of earlier buffers settle first
        self._buffers()
        spec, m = self.spec, self.batch
        nc = spec.n_coeffs
        self._scratch("out", 4 * m * int(np.prod(spec.result_shape_per_vertex)))
        self._scratch("rays", 4 * m * (nc if spec.kind == "glossy" else 1))
        for b in range(spec.bounces):
            self._scratch(f"prev{b}", 4 * self.mesh.n_vertices * nc)
        self.rt.queue.finish()

    def _scratch(self, name: str, nbytes: int):
        """A device buffer kept for the whole run and reused by every batch (at least nbytes).

        Reuse saves an allocation a batch, and Oclgrind needs it: its uninitialised-value checker
        loses track of a buffer's contents when buffers are freed and others allocated between
        the kernel that writes one and the kernel that reads it."""
        buf = self._bufs.get(name)
        if buf is None or buf.size < nbytes:
            buf = cl.Buffer(self.rt.ctx, cl.mem_flags.READ_WRITE, max(4, int(nbytes)))
            self._bufs[name] = buf
        return buf

    def _upload(self, name: str, a: np.ndarray):
        a = np.ascontiguousarray(a, np.float32)
        buf = self._scratch(name, a.nbytes)
        cl.enqueue_copy(self.rt.queue, buf, a)
        return buf

    # -- one batch of one pass ----------------------------------------------------------------
    def _diffuse_direct(self, v0: int, m: int) -> np.ndarray:
        b = self._buffers()
        nc = self.spec.n_coeffs
        out = np.empty((m, nc), np.float32)
        d_out = self._scratch("out", out.nbytes)
        d_rays = self._scratch("rays", 4 * m)
        scale = np.float32(4.0 * self.spec.albedo / self.spec.n_dirs)
        self._launch(self._knl("prt_diffuse_direct"), m, np.uint32(v0), b["pos"], b["nrm"],
                     self._bvh.nodes, self._bvh.verts, np.uint32(self.spec.shadowed),
                     self.seed_lo, self.seed_hi, self.n_z, self.n_phi, self.eps, scale,
                     d_out, d_rays)
        cl.enqueue_copy(self.rt.queue, out, d_out)
        self._count(d_rays, m)
        return out

    def _count(self, d_rays, n: int) -> None:
        rays = np.empty(n, np.uint32)
        cl.enqueue_copy(self.rt.queue, rays, d_rays)
        self.stats.rays += int(rays.sum(dtype=np.int64))

    def _diffuse_bounce(self, v0: int, m: int, pass_index: int, d_prev) -> np.ndarray:
        b = self._buffers()
        out = np.empty((m, self.spec.n_coeffs), np.float32)
        d_out, d_rays = self._scratch("out", out.nbytes), self._scratch("rays", 4 * m)
        scale = np.float32(4.0 * self.spec.albedo / self.spec.n_dirs)
        self._launch(self._knl("prt_diffuse_bounce"), m, np.uint32(v0), b["pos"], b["nrm"],
                     self._bvh.nodes, self._bvh.verts, self._bvh.tri_ids, b["faces"], d_prev,
                     np.uint32(pass_index), self.seed_lo, self.seed_hi, self.n_z, self.n_phi,
                     self.eps, scale, d_out, d_rays)
        cl.enqueue_copy(self.rt.queue, out, d_out)
        self._count(d_rays, m)
        return out

    def _glossy(self, v0: int, m: int, d_prevs: list) -> np.ndarray:
        b = self._buffers()
        nc = self.spec.n_coeffs
        scale = np.float32(4.0 * np.pi / self.spec.n_dirs)
        total = np.empty((m, nc, nc), np.float32)
        part = np.empty_like(total)
        d_out, d_rays = self._scratch("out", total.nbytes), self._scratch("rays", 4 * m * nc)
        knl = self._knl("prt_glossy")
        for p, d_prev in enumerate([b["faces"]] + d_prevs):  # pass 0 reads no prev: any buffer
            knl(self.rt.queue, (m * nc,), (nc,), np.uint32(m), np.uint32(v0), b["pos"], b["nrm"],
                self._bvh.nodes, self._bvh.verts, self._bvh.tri_ids, b["faces"], d_prev,
                np.uint32(p), self.seed_lo, self.seed_hi, self.n_z, self.n_phi, self.eps, scale,
                d_out, d_rays)
            cl.enqueue_copy(self.rt.queue, part if p else total, d_out)
            self._count(d_rays, m * nc)
            if p:
                total += part  # in pass order, so a resumed run adds the same numbers the same way
        return total

    # -- one block of one pass (the unit a worker of pyclrender.distributed computes) ----------
    def compute_block(self, name: str, v0: int, m: int, prev: Sequence[np.ndarray],
                      prev_key=None) -> tuple:
        """Rows ``v0 .. v0 + m`` of pass ``name`` (launches of at most ``self.batch`` vertices)
        and the rays they traced. ``prev`` are the earlier passes the pass reads (``d(b-1)`` for a
        bounce, every ``d`` for the glossy ``transfer``), uploaded once while ``prev_key`` stays
        the same. A vertex's values depend only on (seed, vertex, pass): any split gives the same
        bytes."""
        if m < 1 or v0 < 0 or v0 + m > self.mesh.n_vertices:
            raise ValueError(f"block {v0}..{v0 + m} outside 0..{self.mesh.n_vertices}")
        self._allocate()
        if prev_key is None or prev_key != self._prev_key:
            if name == "transfer":
                self._d_prevs = [self._upload(f"prev{b}", a) for b, a in enumerate(prev)]
            elif name != "d0":
                self._d_prevs = [self._upload(f"prev{int(name[1:]) - 1}", prev[-1])]
            self._prev_key = prev_key
        rays0 = self.stats.rays
        parts = []
        for s in range(v0, v0 + m, self.batch):
            n = min(self.batch, v0 + m - s)
            if name == "transfer":
                parts.append(self._glossy(s, n, self._d_prevs))
            elif name == "d0":
                parts.append(self._diffuse_direct(s, n))
            else:
                parts.append(self._diffuse_bounce(s, n, int(name[1:]), self._d_prevs[0]))
        out = parts[0] if len(parts) == 1 else np.concatenate(parts)
        return out, self.stats.rays - rays0

    # -- the whole run ------------------------------------------------------------------------
    def run(self, arrays: Dict[str, np.ndarray], done: Optional[Dict[str, int]] = None,
            checkpoint: Optional[Callable[[str, int], None]] = None,
            progress: Optional[Callable[[int, int], None]] = None,
            executor: Optional["BlockExecutor"] = None) -> Dict[str, np.ndarray]:
        """Fill ``arrays`` (shapes from :func:`array_shapes`; numpy arrays or memory maps).

        ``done[name]`` vertices of a pass already computed (a resumed run) are skipped;
        ``checkpoint(name, n_done)`` is called when rows up to ``n_done`` are written; ``progress
        (done, total)`` counts vertex-passes. For diffuse the result ``transfer`` is summed at the
        end. ``executor`` computes the blocks elsewhere (:class:`BlockExecutor`, e.g. Dask workers
        in :mod:`pyclrender.distributed.prt`); by default they are computed here, in order.
        """
        spec, nv = self.spec, self.mesh.n_vertices
        done = dict(done or {})
        names = pass_names(spec)
        total_units = nv * len(names)
        finished = sum(min(done.get(n, 0), nv) for n in names)
        if progress:
            progress(finished, total_units)
        if executor is None:
            self._allocate()
        self._prev_key = None                 # arrays of an earlier run may hold other values
        for name in names:
            start = min(done.get(name, 0), nv)
            if start >= nv:
                continue
            t0 = time.perf_counter()
            prev = [arrays[f"d{b}"] for b in range(spec.bounces)] if name == "transfer" else \
                [arrays[f"d{int(name[1:]) - 1}"]] if name != "d0" else []
            step = self.batch if executor is None else executor.block_vertices(self)
            blocks = [(v0, min(step, nv - v0)) for v0 in range(start, nv, step)]
            if executor is None:
                results = ((v0, m) + self.compute_block(name, v0, m, prev, name)
                           for v0, m in blocks)
            else:
                results = executor.map_blocks(self, name, blocks, prev)
            pending, front = {}, start       # blocks may finish out of order: the checkpoint
            for v0, m, out, rays in results:  # only ever covers a contiguous prefix of rows
                arrays[name][v0:v0 + m] = out
                if executor is not None:
                    self.stats.rays += rays
                pending[v0] = m
                finished += m
                while front in pending:
                    front += pending.pop(front)
                    if checkpoint:
                        checkpoint(name, front)
                if progress:
                    progress(finished, total_units)
            self.stats.seconds[name] = self.stats.seconds.get(name, 0.0) + time.perf_counter() - t0
        if spec.kind == "diffuse":
            sum_passes(arrays, spec.bounces)
        return arrays


class BlockExecutor(Protocol):
    """Computes blocks of a pass somewhere else (the scale-out hook of :meth:`TransferRunner.run`).
    """

    def block_vertices(self, runner: TransferRunner) -> int:
        """Vertices a block (a task) of ``runner``'s passes."""

    def map_blocks(self, runner: TransferRunner, name: str, blocks: list,
                   prev: Sequence[np.ndarray]) -> Iterator[tuple]:
        """(v0, m, rows, rays) for every (v0, m) of ``blocks``, in any order; ``rows`` equal
        ``runner.compute_block(name, v0, m, prev)[0]`` bit for bit."""


def sum_passes(arrays: Dict[str, np.ndarray], bounces: int, chunk: int = 1 << 16) -> None:
    """arrays["transfer"] = d0 + d1 + ... in float32, added in pass order (deterministic)."""
    out = arrays["transfer"]
    for s in range(0, len(out), chunk):
        acc = np.array(arrays["d0"][s:s + chunk], np.float32)
        for b in range(1, bounces + 1):
            acc += arrays[f"d{b}"][s:s + chunk]
        out[s:s + chunk] = acc


def precompute_transfer(rt: Runtime, mesh: PRTMesh, spec: TransferSpec,
                        batch_vertices: Optional[int] = None, progress=None,
                        memory_budget: Optional[int] = None) -> np.ndarray:
    """Transfer of ``mesh`` in memory: (V, L**2) vectors or (V, L**2, L**2) matrices, float32.

    Refused with :class:`TransferTooLarge` when its arrays exceed ``memory_budget`` bytes (default:
    the memory available now). :func:`pyclrender.prt.storage.precompute_to_folder` writes to disk
    instead, with resume.
    """
    budget = available_memory() if memory_budget is None else int(memory_budget)
    check_budget(spec, mesh.n_vertices, budget, "the memory budget")
    arrays = {k: np.zeros(s, np.float32) for k, s in array_shapes(spec, mesh.n_vertices).items()}
    TransferRunner(rt, mesh, spec, batch_vertices).run(arrays, progress=progress)
    return arrays["transfer"]


def _selfcheck_mesh() -> PRTMesh:
    """A sphere over a slab (occlusion and interreflection), built without any mesh file."""
    import trimesh

    from .mesh import prt_mesh
    s = trimesh.creation.icosphere(0)
    b = trimesh.creation.box((3, 0.2, 3))
    b.apply_translation((0, -1.2, 0))
    m = trimesh.util.concatenate([s, b])
    return prt_mesh(m.vertices, m.faces)


@check("prt: transfer kernels vs numpy + Embree")
def _check_transfer(rt: Runtime) -> tuple:
    from .reference import ReferenceTransfer

    mesh = _selfcheck_mesh()
    spec = TransferSpec(kind="glossy", material="phong:20", order=2,
                        samples=16 if rt.oclgrind else 64, bounces=1, seed=1)
    arrays = {k: np.zeros(s, np.float32) for k, s in array_shapes(spec, mesh.n_vertices).items()}
    TransferRunner(rt, mesh, spec, batch_vertices=7).run(arrays)
    n_z, n_phi = spec.strata
    ref = ReferenceTransfer(mesh, spec.lmax, spec.seed, n_z, n_phi, float(np.float32(
        spec.offset * mesh.scale())))
    d0 = ref.diffuse_direct(True, spec.albedo)
    want = ref.glossy_direct() + ref.glossy_bounce(d0, 1)
    err = max(float(np.abs(arrays["d0"] - d0).max() / np.abs(d0).max()),
              float(np.abs(arrays["transfer"] - want).max() / np.abs(want).max()))
    return err, 1e-5
