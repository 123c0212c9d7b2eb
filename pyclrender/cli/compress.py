"""``pyclrender compress NAME.prt --clusters K --components N -o NAME.cpca``: LPCA of transfer.

One progress line per LPCA iteration (objective, fraction of distance computations skipped by
SortCluster's bounds, seconds). A run stopped by Ctrl-C or a kill leaves ``NAME.cpca.partial/``;
the same command started again resumes after the last finished iteration and writes the same
bytes an uninterrupted run would. ``--workers N`` / ``--scheduler ADDRESS`` run the
classification and the subspace updates on Dask workers (:mod:`pyclrender.distributed.lpca`),
with the same bytes.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ..device import get_runtime
from .scale import TaskLine, add_scale_options, cluster_from_args, wants_cluster


def register(sub, add_device_option) -> None:
    from ..compression.classify import STRATEGIES
    from ..compression.seeding import INITS

    p = sub.add_parser("compress", help="compress a NAME.prt folder by local PCA into "
                                        "NAME.cpca, resumable per iteration")
    p.add_argument("prt", help="a NAME.prt folder made by `pyclrender precompute`")
    p.add_argument("--clusters", "-k", type=int, required=True, help="number of clusters K")
    p.add_argument("--components", "-n", type=int, required=True,
                   help="subspace dimension N a cluster (below the transfer's dimension)")
    p.add_argument("--init", choices=list(INITS), default="sortmeans++")
    p.add_argument("--classify", choices=sorted(STRATEGIES), default="sortcluster",
                   help="sortcluster (distance bounds on the device) or brute; same labels")
    p.add_argument("--max-iter", type=int, default=100)
    p.add_argument("--tol", type=float, default=1e-6,
                   help="stop when the objective falls by a relative amount <= TOL")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", required=True, help="output folder NAME.cpca")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no per-iteration lines")
    add_device_option(p)
    add_scale_options(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from ..prt.compressed import compress_to_folder
    from ..prt.storage import TransferFileError, load_transfer
    from . import UsageError

    out = Path(args.output)
    if out.suffix != ".cpca":
        raise UsageError(f"-o {args.output}: the output must be a folder named NAME.cpca")
    src = Path(args.prt)
    if src.suffix != ".prt":
        raise UsageError(f"{args.prt}: the input must be a NAME.prt folder made by "
                         "`pyclrender precompute`")
    try:
        data = load_transfer(src)
    except TransferFileError as exc:
        raise UsageError(str(exc)) from None
    scale = wants_cluster(args)
    rt = get_runtime(args.device) if args.classify == "sortcluster" and not scale else None
    quiet = args.quiet or args.json
    tasks = TaskLine()

    def on_iteration(state, row):
        if quiet:
            return
        total = row["computed"] + row["skipped"]
        skipped = f"{row['skipped'] / total:6.1%}" if total else "   -  "
        print(f"compress iteration {state.iteration:3d}: phi {state.phi_raw:.6e}  skipped "
              f"{skipped}  changed {state.n_changed:,}  {row['seconds']:.3f} s {tasks.text}",
              file=sys.stderr, flush=True)

    def log(text):  # resuming or discarding a partial run is worth saying even with --quiet
        print(text, file=sys.stderr, flush=True)
    def compress(engine=None):
        try:
            return compress_to_folder(data, out, args.clusters, args.components, init=args.init,
                                      classify=args.classify, max_iter=args.max_iter,
                                      tol=args.tol, seed=args.seed, rt=rt,
                                      on_iteration=on_iteration, log=log, engine=engine)
        except ValueError as exc:
            raise UsageError(f"{args.prt}: {exc}") from None
    if scale:
        from ..distributed.lpca import DaskEngine

        with cluster_from_args(args, need_device=args.classify != "brute") as cluster:
            path = compress(DaskEngine(cluster, data.path / "transfer.npy",
                                       len(data.transfer), int(np.prod(data.transfer.shape[1:])),
                                       tasks))
    else:
        try:
            path = compress()
        finally:
            if rt is not None:
                rt.close()
    meta = json.loads((path / "meta.json").read_text())
    total = meta["distances_computed"] + meta["distances_skipped"]
    summary = {"output": str(path), "prt": str(src), "vertices": meta["n_vertices"],
               "dim": meta["dim"], "clusters": meta["n_clusters"],
               "components": meta["n_components"], "init": meta["init"],
               "classify": meta["classify"], "iterations": meta["iterations"],
               "converged": meta["converged"], "objective": meta["objective"],
               "skipped_fraction": meta["distances_skipped"] / total if total else 0.0,
               "seconds": meta["seconds_this_run"], "device": meta["device"]}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{src.name}: {summary['vertices']:,} vectors of dimension {summary['dim']} -> "
              f"{summary['clusters']} clusters x {summary['components']} components "
              f"({summary['init']}, {summary['classify']} on {summary['device']})")
        print(f"  {summary['iterations']} iterations, phi_var "
              f"{summary['objective']['phi_var']:.4e}, {summary['skipped_fraction']:.1%} of "
              f"distances skipped, {summary['seconds']:.2f} s this run; wrote {path}")
    return 0


def main(argv=None) -> int:
    """Run this command alone, as ``python -m pyclrender.cli.compress`` (the tests' subprocesses do),
    with the CLI's own error handling and exit codes."""
    from . import main as cli_main

    return cli_main(["compress"] + list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
