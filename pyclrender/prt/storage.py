"""``NAME.prt/`` folders: meta.json plus memory-mappable .npy arrays, written atomically, resumable.

Layout of a finished folder::

    NAME.prt/meta.json       format, mesh hash, counts, spec (type, order, material, samples,
                             bounces, seed, ...), device, timings
    NAME.prt/transfer.npy    float32 (V, L**2) vectors or (V, L**2, L**2) matrices
    NAME.prt/vertices.npy, triangles.npy, normals.npy   the mesh the transfer belongs to

A run works in ``NAME.prt.partial/``: ``job.json`` (what is being computed), the pass arrays as
.npy memory maps, and ``progress.json`` (vertices finished a pass), replaced atomically after each
batch's rows are flushed. A run stopped at any point (Ctrl-C, kill) and started again with the same
job goes on from the last recorded batch; rows past it are recomputed, and since every vertex's
values depend only on (seed, vertex, pass) the result is bit-identical to an uninterrupted run.
When all passes are done the folder gets its meta.json and is renamed to ``NAME.prt``.
"""
from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np
from numpy.lib.format import open_memmap

from ..device import Runtime
from ..imageio.atomic import replace_folder, write_json
from .mesh import PRTMesh, prt_mesh
from .spec import TransferSpec
from .transfer import TransferRunner, array_shapes, check_budget

FORMAT = "pyclrender-prt"
VERSION = 1
MESH_ARRAYS = ("vertices", "triangles", "normals")


class TransferFileError(ValueError):
    """A NAME.prt folder is missing, malformed, or belongs to another mesh."""


@dataclass
class PRTData:
    """A loaded transfer: meta, the (memory-mapped) transfer array and its mesh."""

    meta: dict
    transfer: np.ndarray
    mesh: PRTMesh
    path: Path

    @property
    def spec(self) -> TransferSpec:
        return TransferSpec.from_meta(self.meta["spec"])


def _job(mesh: PRTMesh, spec: TransferSpec) -> dict:
    return {"format": FORMAT, "version": VERSION, "mesh_hash": mesh.digest(),
            "n_vertices": mesh.n_vertices, "spec": spec.to_meta()}


def partial_path(out: Path) -> Path:
    return out.with_name(out.name + ".partial")


def read_folder_meta(path: Path, error: type, kind: str, fmt: str, version) -> dict:
    """meta.json of a finished output folder (.prt, .cpca), checked for its format and version;
    ``error`` (a ValueError subclass) names the file and what is wrong."""
    meta_path = path / "meta.json"
    if not meta_path.is_file():
        hint = " (an unfinished run: start it again to resume)" if \
            partial_path(path).is_dir() else ""
        raise error(f"{path}: no meta.json, not a finished {kind} folder{hint}")
    try:
        meta = json.loads(meta_path.read_text())
    except ValueError as exc:
        raise error(f"{meta_path}: not JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise error(f"{meta_path}: not a JSON object")
    if meta.get("format") != fmt or meta.get("version") != version:
        raise error(f"{meta_path}: format {meta.get('format')!r} version "
                    f"{meta.get('version')!r}, expected {fmt!r} {version}")
    return meta


def precompute_to_folder(rt: Runtime, mesh: PRTMesh, spec: TransferSpec, out,
                         batch_vertices: Optional[int] = None,
                         progress: Optional[Callable[[int, int], None]] = None,
                         log: Callable[[str], None] = lambda s: None,
                         disk_budget: Optional[int] = None, executor=None) -> Path:
    """Compute the transfer of ``mesh`` into the folder ``out`` (e.g. ``horse.prt``), resuming an
    interrupted run of the same job. Refuses (:class:`~.transfer.TransferTooLarge`) a job whose
    arrays exceed the free disk space (or ``disk_budget`` bytes). Returns the folder.

    ``executor`` (a :class:`~.transfer.BlockExecutor`, e.g. Dask workers) computes the blocks
    elsewhere; ``rt`` may then be None. The bytes written are the same either way."""
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"output folder {parent} does not exist (for {out})")
    work = partial_path(out)
    job = _job(mesh, spec)
    shapes = array_shapes(spec, mesh.n_vertices)
    done: dict = {}
    if work.is_dir():
        try:
            same = json.loads((work / "job.json").read_text()) == job
            done = json.loads((work / "progress.json").read_text()) if same else {}
        except (OSError, ValueError):
            same = False
        if same:
            log(f"resuming {work}: " + ", ".join(f"{k} {v}/{mesh.n_vertices}"
                                                 for k, v in sorted(done.items())))
        else:
            log(f"discarding {work}: it holds another job")
            shutil.rmtree(work)
            done = {}
    if not work.is_dir():
        budget = shutil.disk_usage(parent).free if disk_budget is None else int(disk_budget)
        check_budget(spec, mesh.n_vertices, budget, f"the disk at {parent}")
        work.mkdir()
        for name, shape in shapes.items():
            open_memmap(work / f"{name}.npy", mode="w+", dtype=np.float32, shape=shape).flush()
        write_json(work / "progress.json", {})
        write_json(work / "job.json", job)
    arrays = {name: open_memmap(work / f"{name}.npy", mode="r+") for name in shapes}
    for name, a in arrays.items():
        if a.shape != shapes[name] or a.dtype != np.float32:
            raise TransferFileError(f"{work / (name + '.npy')}: shape {a.shape} {a.dtype}, "
                                    f"expected {shapes[name]} float32; delete {work} to restart")

    def checkpoint(name: str, n_done: int) -> None:
        arrays[name].flush()  # rows reach the file before progress says they exist
        done[name] = n_done
        write_json(work / "progress.json", done)

    t0 = time.perf_counter()
    if executor is not None and batch_vertices is None:
        batch_vertices = executor.batch_vertices(spec, mesh.n_vertices)
    runner = TransferRunner(rt, mesh, spec, batch_vertices)
    runner.run(arrays, done, checkpoint, progress, executor=executor)
    arrays["transfer"].flush()
    seconds = time.perf_counter() - t0
    del arrays
    for name in shapes:
        if name != "transfer":
            (work / f"{name}.npy").unlink()
    for name in MESH_ARRAYS:
        np.save(work / f"{name}.npy", getattr(mesh, name))
    meta = dict(job)
    meta.update({"type": spec.kind, "order": spec.order, "n_coeffs": spec.n_coeffs,
                 "material": spec.material, "samples": spec.n_dirs, "bounces": spec.bounces,
                 "seed": int(spec.seed), "n_triangles": int(len(mesh.triangles)),
                 "source": mesh.source,
                 "device": executor.device_name if executor is not None else rt.name,
                 "timings": {"seconds_this_run": seconds, "passes": runner.stats.seconds},
                 "rays_this_run": runner.stats.rays, "batch_vertices": runner.batch,
                 "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    (work / "progress.json").unlink()
    (work / "job.json").unlink()
    write_json(work / "meta.json", meta)
    replace_folder(work, out)
    return out


def read_npy(path: Path, error: type, mmap: bool = False) -> np.ndarray:
    """One ``.npy`` array of an output folder; ``error`` names the file when it is missing,
    truncated or not an array (no pickles: ``allow_pickle`` stays off)."""
    if not path.is_file():
        raise error(f"{path.parent}: {path.name} is missing")
    try:
        return np.load(path, mmap_mode="r" if mmap else None)
    except Exception as exc:  # numpy raises many types for a damaged header or body
        raise error(f"{path}: not a readable .npy array ({type(exc).__name__}: {exc})") from None


def stored_mesh(arrays: dict, source: str, where: Path, error: type) -> PRTMesh:
    """The mesh kept in an output folder, or ``error`` naming the folder."""
    try:
        return prt_mesh(arrays["vertices"], arrays["triangles"], arrays["normals"], source)
    except ValueError as exc:
        raise error(f"{where}: stored mesh: {exc}") from None


def load_transfer(path, mesh: Optional[PRTMesh] = None, mmap: bool = True) -> PRTData:
    """Open a ``NAME.prt`` folder, checking meta, shapes and the mesh hash.

    Parameters
    ----------
    path : path of the folder
    mesh : PRTMesh, optional
        When given, refused unless it is the mesh the transfer was computed for.
    mmap : bool, default=True
        Memory-map the transfer array (read-only) instead of reading it.
    """
    path = Path(path)
    meta = read_folder_meta(path, TransferFileError, ".prt", FORMAT, VERSION)
    meta_path = path / "meta.json"
    try:
        spec = TransferSpec.from_meta(meta["spec"])
        nv = int(meta["n_vertices"])
    except (KeyError, TypeError, ValueError) as exc:
        raise TransferFileError(f"{meta_path}: bad spec or counts ({exc})") from None
    arrays = {name: read_npy(path / f"{name}.npy", TransferFileError,
                             mmap=mmap and name == "transfer")
              for name in ("transfer",) + MESH_ARRAYS}
    want = array_shapes(spec, nv)["transfer"]
    t = arrays["transfer"]
    if t.shape != want or t.dtype != np.float32:
        raise TransferFileError(f"{path}/transfer.npy: {t.shape} {t.dtype}, meta.json says "
                                f"{want} float32")
    stored = stored_mesh(arrays, str(meta.get("source", "")), path, TransferFileError)
    if stored.n_vertices != nv or stored.digest() != meta["mesh_hash"]:
        raise TransferFileError(f"{path}: the stored mesh does not match meta.json's hash")
    if mesh is not None and mesh.digest() != meta["mesh_hash"]:
        raise TransferFileError(
            f"{path}: computed for another mesh ({nv:,} vertices, hash "
            f"{meta['mesh_hash'][:12]}), not {mesh.source or 'this mesh'} "
            f"({mesh.n_vertices:,} vertices, hash {mesh.digest()[:12]})")
    return PRTData(meta, t, stored, path)
