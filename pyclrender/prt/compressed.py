"""``NAME.cpca/`` folders: transfer compressed by LPCA, written atomically, resumable per iteration.

Layout of a finished folder::

    NAME.cpca/meta.json          format, the source .prt's meta and hash, k, n, init, classify,
                                 seed, max_iter, tol, iterations, objective history, timings
    NAME.cpca/labels.npy         int32 (V,) cluster of every vertex
    NAME.cpca/means.npy          float32 (k, D) cluster means (D = L**2, or L**4 for matrices
                                 flattened row-major)
    NAME.cpca/components.npy     float32 (k, n, D) orthonormal rows (zero rows where a cluster
                                 had too few vertices)
    NAME.cpca/coefficients.npy   float32 (V, n) coordinates of every vertex in its subspace
    NAME.cpca/vertices.npy, triangles.npy, normals.npy   the mesh, so relighting needs no .prt

A run works in ``NAME.cpca.partial/``: ``job.json`` (source hash and settings) and, after every
LPCA iteration, a folder ``iter-NNNNNN/`` with that state's float64 arrays, then ``progress.json``
naming it (replaced atomically, so it only ever names a complete folder). Started again with the
same job, the run continues from that state; LPCA draws random numbers only while seeding and
every later step is a function of the saved arrays, so the result is bit-identical.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from ..compression.classify import STRATEGIES
from ..compression.iterate import IterationState, lpca_iterations
from ..compression.lpca import assign, check_array
from ..compression.objective import normalisers, normalised, objective_raw
from ..compression.seeding import INITS
from ..device import Runtime
from ..imageio.atomic import replace_folder, write_json
from .mesh import PRTMesh
from .spec import TransferSpec
from .storage import (MESH_ARRAYS, PRTData, TransferFileError, partial_path, read_folder_meta,
                      read_npy, stored_mesh)

FORMAT = "pyclrender-cpca"
VERSION = 1
STATE_ARRAYS = ("labels", "means", "components", "n_components")


class CompressedFileError(ValueError):
    """A NAME.cpca folder is missing, malformed, or inconsistent."""


@dataclass
class CompressedData:
    """A loaded compressed transfer: LPCA model, per-vertex coefficients and the mesh."""

    meta: dict
    labels: np.ndarray
    means: np.ndarray
    components: np.ndarray
    coefficients: np.ndarray
    mesh: PRTMesh
    path: Path

    @property
    def spec(self) -> TransferSpec:
        return TransferSpec.from_meta(self.meta["source"]["spec"])

    @property
    def transfer_shape(self) -> tuple:
        """Shape of one vertex's transfer: (L**2,) or (L**2, L**2)."""
        return tuple(self.meta["transfer_shape"])


def transfer_vectors(data: PRTData) -> np.ndarray:
    """The transfer as float64 rows (V, D): vectors as they are, matrices flattened row-major."""
    t = np.asarray(data.transfer, dtype=np.float64)
    flat = t.reshape(len(t), -1)
    bad = ~np.isfinite(flat).all(axis=1)
    if bad.any():
        v = int(np.argmax(bad))
        raise TransferFileError(f"{data.path}/transfer.npy: the transfer of vertex {v} holds NaN "
                                f"or Inf ({int(bad.sum()):,} of {len(flat):,} vertices do)")
    return check_array(flat, name=f"{data.path}/transfer.npy")


def source_digest(data: PRTData) -> str:
    """SHA-256 of the transfer's bytes and the mesh hash: which .prt a .cpca was made from."""
    h = hashlib.sha256(data.meta["mesh_hash"].encode())
    h.update(repr((data.transfer.shape, str(data.transfer.dtype))).encode())
    t = data.transfer
    step = max(1, (1 << 24) // max(1, t[0].nbytes))          # ~16 MB at a time
    for s in range(0, len(t), step):
        h.update(np.ascontiguousarray(t[s:s + step]).tobytes())
    return h.hexdigest()


def check_settings(n_vectors: int, dim: int, n_clusters: int, n_components: int, init: str,
                   classify: str, max_iter: int, tol: float) -> None:
    """ValueError naming the setting that cannot compress V vectors of dimension D."""
    for name, v, lo in (("n_clusters", n_clusters, 1), ("n_components", n_components, 1),
                        ("max_iter", max_iter, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"{name}={v!r}: expected an integer >= {lo}")
    if n_clusters > n_vectors:
        raise ValueError(f"n_clusters={n_clusters} exceeds the number of vertices ({n_vectors})")
    if n_components >= dim:
        raise ValueError(f"n_components={n_components} must be below the transfer's dimension "
                         f"{dim}")
    if not (isinstance(tol, (int, float)) and tol >= 0):
        raise ValueError(f"tol={tol!r}: expected a number >= 0")
    if init not in INITS:
        raise ValueError(f"init={init!r}: expected one of {list(INITS)}")
    if classify not in STRATEGIES:
        raise ValueError(f"classify={classify!r}: expected one of {sorted(STRATEGIES)}")


def _save_state(folder: Path, state: IterationState) -> None:
    folder.mkdir()
    for name in STATE_ARRAYS:
        with open(folder / f"{name}.npy", "wb") as f:
            np.save(f, getattr(state, name))
            f.flush()
            os.fsync(f.fileno())
    write_json(folder / "state.json", {"iteration": state.iteration, "phi_raw": state.phi_raw,
                                        "converged": state.converged})


def _load_state(folder: Path) -> IterationState:
    s = json.loads((folder / "state.json").read_text())
    a = {name: np.load(folder / f"{name}.npy") for name in STATE_ARRAYS}
    return IterationState(int(s["iteration"]), a["labels"], a["means"], a["components"],
                          a["n_components"], float(s["phi_raw"]), None, 0.0, 0.0, 0, 0,
                          converged=bool(s["converged"]))


def _resume(work: Path, job: dict, log) -> tuple:
    """(state, progress) recorded in ``work`` for this job, else (None, None) and a fresh folder."""
    if work.is_dir():
        try:
            if json.loads((work / "job.json").read_text()) == job:
                progress = json.loads((work / "progress.json").read_text())
                state = _load_state(work / progress["folder"])
                log(f"resuming {work} after iteration {state.iteration}")
                return state, progress
            log(f"discarding {work}: it holds another job")
        except (OSError, ValueError, KeyError):
            log(f"discarding {work}: no complete checkpoint")
        shutil.rmtree(work)
    work.mkdir()
    write_json(work / "job.json", job)
    return None, None


def compress_to_folder(data: PRTData, out, n_clusters: int, n_components: int,
                       init: str = "sortmeans++", classify: str = "sortcluster",
                       max_iter: int = 100, tol: float = 1e-6, seed: int = 0,
                       rt: Optional[Runtime] = None,
                       on_iteration: Optional[Callable[[IterationState, dict], None]] = None,
                       log: Callable[[str], None] = lambda s: None, engine=None) -> Path:
    """Compress a loaded ``NAME.prt`` into the folder ``out`` (``NAME.cpca``) by LPCA.

    Parameters
    ----------
    data : PRTData from :func:`~.storage.load_transfer`
    n_clusters, n_components : int
        k clusters of n-dimensional affine subspaces (n below the transfer's dimension).
    init, classify, max_iter, tol : as :class:`pyclrender.compression.LPCA`
    seed : int
        Seeds ``numpy.random.default_rng``; the same as ``LPCA(random_state=seed)``.
    rt : Runtime, optional
        Device for SortCluster's bound kernel (None = its numpy path; labels are identical).
    on_iteration : callable(state, row), optional
        Called after each iteration is checkpointed; ``row`` has phi_raw, computed, skipped,
        seconds. Resumed iterations are not repeated.
    engine : optional
        Where classification and subspace updates run (``lpca_iterations``'s ``engine``, e.g.
        Dask workers, :func:`pyclrender.distributed.lpca.dask_engine`); the bytes written are
        the same as without. It also makes the final assignment and the coefficients
        (``engine.assign``, ``engine.coefficients``).
    """
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"output folder {parent} does not exist (for {out})")
    X = transfer_vectors(data)
    check_settings(*X.shape, n_clusters, n_components, init, classify, max_iter, tol)
    job = {"format": FORMAT, "version": VERSION, "source_hash": source_digest(data),
           "n_clusters": int(n_clusters), "n_components": int(n_components), "init": init,
           "classify": classify, "max_iter": int(max_iter), "tol": float(tol), "seed": int(seed)}
    work = partial_path(out)
    state, progress = _resume(work, job, log)
    progress = progress or {"history": [], "rows": []}
    t0 = time.perf_counter()
    if state is None or not state.converged:
        t_it = time.perf_counter()
        for state in lpca_iterations(X, n_clusters, n_components, init, classify, max_iter, tol,
                                     np.random.default_rng(seed), rt, resume_from=state,
                                     engine=engine):
            if state.iteration == 0 or state.n_changed:      # a no-change round repeats phi
                progress["history"].append(state.phi_raw)
            st = state.stats
            row = {"iteration": state.iteration, "phi_raw": state.phi_raw,
                   "computed": st.computed if st else 0, "skipped": st.skipped if st else 0,
                   "n_changed": state.n_changed, "seconds": time.perf_counter() - t_it}
            progress["rows"].append(row)
            name = f"iter-{state.iteration:06d}"
            _save_state(work / name, state)
            old = progress.get("folder")
            progress["folder"] = name
            write_json(work / "progress.json", progress)
            if old and old != name:
                shutil.rmtree(work / old, ignore_errors=True)
            if on_iteration is not None:
                on_iteration(state, row)
            t_it = time.perf_counter()
    seconds = time.perf_counter() - t0
    # the estimator's last assignment (LPCA.fit): labels are the final model's nearest subspaces
    labels = assign(X, state.means, state.components) if engine is None else \
        engine.assign(state.means, state.components)
    phi = state.phi_raw
    history = list(progress["history"])
    if np.any(labels != state.labels):
        phi = objective_raw(X, labels, state.means, state.components)
        history.append(phi)
    coefs = np.einsum("vld,vd->vl", state.components[labels], X - state.means[labels]) \
        if engine is None else engine.coefficients(state.means, state.components, labels)
    final = {"labels": labels.astype(np.int32), "means": state.means.astype(np.float32),
             "components": state.components.astype(np.float32),
             "coefficients": coefs.astype(np.float32)}
    final.update({name: getattr(data.mesh, name) for name in MESH_ARRAYS})
    for name, a in final.items():
        np.save(work / f"{name}.npy", a)
    rows = progress["rows"]
    computed = sum(r["computed"] for r in rows)
    skipped = sum(r["skipped"] for r in rows)
    meta = dict(job)
    meta.update({"source": data.meta, "source_path": str(data.path),
                 "transfer_shape": list(data.transfer.shape[1:]), "n_vertices": int(len(X)),
                 "dim": int(X.shape[1]), "iterations": int(state.iteration),
                 "converged": bool(state.converged), "objective_history": history,
                 "objective": normalised(phi, normalisers(X)),
                 "n_components_per_cluster": [int(u) for u in state.n_components],
                 "distances_computed": int(computed), "distances_skipped": int(skipped),
                 "iteration_rows": rows, "seconds_this_run": seconds,
                 "device": engine.device_name if engine is not None else
                 rt.name if rt is not None else "numpy",
                 "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    write_json(work / "meta.json", meta)
    for p in list(work.iterdir()):
        if p.is_dir():
            shutil.rmtree(p)
    (work / "progress.json").unlink()
    (work / "job.json").unlink()
    replace_folder(work, out)
    return out


def load_compressed(path) -> CompressedData:
    """Open a ``NAME.cpca`` folder, checking format, shapes, label range and the mesh hash."""
    path = Path(path)
    meta = read_folder_meta(path, CompressedFileError, ".cpca", FORMAT, VERSION)
    meta_path = path / "meta.json"
    a = {name: read_npy(path / f"{name}.npy", CompressedFileError)
         for name in ("labels", "means", "components", "coefficients") + MESH_ARRAYS}
    try:
        nv, k, n, d = (int(meta[key]) for key in ("n_vertices", "n_clusters", "n_components",
                                                   "dim"))
        mesh_hash = meta["source"]["mesh_hash"]
    except (KeyError, TypeError, ValueError) as exc:
        raise CompressedFileError(f"{meta_path}: bad counts ({exc})") from None
    want = {"labels": (nv,), "means": (k, d), "components": (k, n, d), "coefficients": (nv, n)}
    for name, shape in want.items():
        if a[name].shape != shape:
            raise CompressedFileError(f"{path}/{name}.npy: shape {a[name].shape}, meta.json "
                                      f"says {shape}")
    if not np.issubdtype(a["labels"].dtype, np.integer):
        raise CompressedFileError(f"{path}/labels.npy: {a['labels'].dtype}, not integer ids")
    for name in ("means", "components", "coefficients"):
        if not np.isfinite(a[name]).all():
            raise CompressedFileError(f"{path}/{name}.npy: holds NaN or Inf")
    if a["labels"].size and (a["labels"].min() < 0 or a["labels"].max() >= k):
        raise CompressedFileError(f"{path}/labels.npy: cluster ids outside 0..{k - 1}")
    mesh = stored_mesh(a, str(meta["source"].get("source", "")), path, CompressedFileError)
    if mesh.n_vertices != nv or mesh.digest() != mesh_hash:
        raise CompressedFileError(f"{path}: the stored mesh does not match meta.json's hash")
    return CompressedData(meta, a["labels"], a["means"], a["components"], a["coefficients"],
                          mesh, path)


def reconstruct_transfer(cdata: CompressedData) -> np.ndarray:
    """The transfer LPCA represents, mu_l + U_l^T c per vertex, float64 in the .prt's shape."""
    lab = cdata.labels
    flat = cdata.means[lab].astype(np.float64) + np.einsum(
        "vl,vld->vd", cdata.coefficients.astype(np.float64),
        cdata.components[lab].astype(np.float64))
    return flat.reshape((len(lab),) + cdata.transfer_shape)
