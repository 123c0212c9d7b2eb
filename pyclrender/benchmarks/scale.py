"""``bench scale``: the PRT precompute and an LPCA fit on 1 and N Dask workers against the plain run.

Every run is a fresh process, so each gets the cores it is meant to have: the plain run with PoCL
and BLAS limited to ``cores`` threads (one by default) and local workers with ``cores`` PoCL threads
each (so 2 workers use 2 cores). A run's seconds are those of the job alone (``precompute_to_folder``
or ``compress_to_folder``, from the call to the folder's rename: BVH build, kernel loads, transfers,
final assignment and writes included); the cluster's start (processes, imports, opening the
devices) is reported apart as stage ``start``. Columns of ``scale.csv``:

* ``workers``: 0 for the plain single-process run;
* ``speedup``: seconds with 1 worker / seconds with this many (1.0 for 1 worker);
* ``overhead_fraction``: (workers x seconds - plain seconds) / plain seconds, the share of the
  plain run's work lost to the distributed path (0 for perfect scaling; for 1 worker it is the
  distributed path's own overhead).

Bytes are compared across all runs of a stage (``transfer.npy``; the ``.cpca`` arrays); a
difference fails the benchmark.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

COLUMNS = ("stage", "workers", "seconds", "speedup", "overhead_fraction")
CPCA_ARRAYS = ("labels", "means", "components", "coefficients")


def _job(argv: Sequence[str]) -> dict:
    """One timed run in this process (the child side of :func:`run_job`)."""
    kind, workers, cores = argv[0], int(argv[1]), int(argv[2])
    opts = json.loads(argv[3])
    from ..prt.storage import load_transfer
    t0 = time.perf_counter()
    cm = None
    start = 0.0
    if workers:
        from ..distributed import connect
        cm = connect(workers, device=opts.get("device"), cores_per_worker=cores)
        cluster = cm.__enter__()
        start = time.perf_counter() - t0
    try:
        if kind == "precompute":
            from ..device import get_runtime
            from ..prt.mesh import load_prt_mesh
            from ..prt.spec import TransferSpec
            from ..prt.storage import precompute_to_folder
            mesh = load_prt_mesh(opts["mesh"])
            spec = TransferSpec(**opts["spec"])
            if workers:
                from ..distributed.prt import DaskBlockExecutor
                ex = DaskBlockExecutor(cluster)
                t1 = time.perf_counter()
                precompute_to_folder(None, mesh, spec, opts["out"], executor=ex)
            else:
                rt = get_runtime(opts.get("device"))
                t1 = time.perf_counter()
                precompute_to_folder(rt, mesh, spec, opts["out"])
        else:
            import numpy as np

            from ..prt.compressed import compress_to_folder
            data = load_transfer(opts["prt"])
            engine = rt = None
            if workers:
                from ..distributed.lpca import DaskEngine
                engine = DaskEngine(cluster, data.path / "transfer.npy", len(data.transfer),
                                    int(np.prod(data.transfer.shape[1:])))
            else:
                from ..device import get_runtime
                rt = get_runtime(opts.get("device"))
            t1 = time.perf_counter()
            compress_to_folder(data, opts["out"], opts["k"], opts["n"], init=opts["init"],
                               max_iter=opts["iters"], tol=0.0, seed=0, rt=rt, engine=engine)
        seconds = time.perf_counter() - t1
    finally:
        if cm is not None:
            cm.__exit__(None, None, None)
    return {"seconds": seconds, "start": start}


def run_job(kind: str, workers: int, cores: int, opts: dict) -> dict:
    """:func:`_job` in a fresh interpreter; the plain run's PoCL and BLAS get ``cores`` threads
    (the workers' are set by :func:`pyclrender.distributed.cluster.worker_env`)."""
    env = dict(os.environ)
    if not workers:
        env.update({"POCL_MAX_PTHREAD_COUNT": str(cores), "POCL_CPU_MAX_CU_COUNT": str(cores),
                    "OPENBLAS_NUM_THREADS": str(cores), "OMP_NUM_THREADS": str(cores)})
    cmd = [sys.executable, "-m", "pyclrender.benchmarks.scale", kind, str(workers), str(cores),
           json.dumps(opts)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"bench scale: {kind} with {workers} workers failed:\n{res.stderr}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _same(folders: Sequence[Path], names: Sequence[str]) -> bool:
    first = folders[0]
    return all((f / f"{n}.npy").read_bytes() == (first / f"{n}.npy").read_bytes()
               for f in folders[1:] for n in names)


def _rows(stage: str, plain: dict, runs: dict) -> list:
    base = runs[1]["seconds"]
    rows = [{"stage": stage, "workers": 0, "seconds": plain["seconds"]}]
    for w, r in sorted(runs.items()):
        rows.append({"stage": stage, "workers": w, "seconds": r["seconds"],
                     "speedup": base / r["seconds"],
                     "overhead_fraction": (w * r["seconds"] - plain["seconds"]) /
                     plain["seconds"]})
    return rows


def bench_scale(mesh, work: Path, workers: Sequence[int] = (1, 2), order: int = 5,
                samples: int = 1024, clusters: int = 128, components: int = 8, iters: int = 8,
                init: str = "random", cores: int = 1, device=None,
                progress: Callable[[str], None] = lambda s: None) -> list:
    """Rows of :data:`COLUMNS` for the glossy precompute of ``mesh`` (Phong 20, order ``order``,
    ``samples`` directions) and an LPCA fit of its transfer (k, n, ``iters`` iterations from
    ``init`` seeds), plain and on each count of ``workers``; ``work`` holds the outputs."""
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    spec = {"kind": "glossy", "order": order, "samples": samples, "material": "phong:20",
            "albedo": 0.2, "specular": 0.8}
    rows, starts = [], []
    folders = {}
    for w in [0] + list(workers):
        out = work / f"w{w}.prt"
        res = run_job("precompute", w, cores, {"mesh": str(mesh), "spec": spec,
                                               "out": str(out), "device": device})
        folders[w] = (out, res)
        progress(f"precompute, {w} workers: {res['seconds']:.2f} s (start {res['start']:.2f} s)")
    if not _same([f for f, _ in folders.values()], ("transfer",)):
        raise RuntimeError("bench scale: the precomputed transfers differ between runs")
    rows += _rows("precompute", folders[0][1], {w: folders[w][1] for w in workers})
    starts += [(w, folders[w][1]["start"]) for w in workers]
    prt = folders[0][0]
    cfolders = {}
    for w in [0] + list(workers):
        out = work / f"w{w}.cpca"
        res = run_job("compress", w, cores, {"prt": str(prt), "out": str(out), "k": clusters,
                                             "n": components, "iters": iters, "init": init,
                                             "device": device})
        cfolders[w] = (out, res)
        progress(f"lpca, {w} workers: {res['seconds']:.2f} s (start {res['start']:.2f} s)")
    if not _same([f for f, _ in cfolders.values()], CPCA_ARRAYS):
        raise RuntimeError("bench scale: the LPCA fits differ between runs")
    rows += _rows("lpca", cfolders[0][1], {w: cfolders[w][1] for w in workers})
    starts += [(w, cfolders[w][1]["start"]) for w in workers]
    for w in workers:                     # a cluster's start, the mean of its two starts
        s = [t for ww, t in starts if ww == w]
        rows.append({"stage": "start", "workers": w, "seconds": sum(s) / len(s)})
    return rows


if __name__ == "__main__":
    print(json.dumps(_job(sys.argv[1:])))
