"""``pyclrender precompute MESH -o NAME.prt``: PRT transfer vectors or matrices of a mesh.

A run stopped by Ctrl-C or a kill leaves ``NAME.prt.partial/``; the same command started again
resumes from its last finished batch and writes the same bytes an uninterrupted run would.
``--workers N`` / ``--scheduler ADDRESS`` compute the blocks of vertices on Dask workers
(:mod:`pyclrender.distributed.prt`), with the same bytes.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..device import get_runtime
from .progress import Progress
from .scale import TaskLine, add_scale_options, cluster_from_args, wants_cluster


def register(sub, add_device_option) -> None:
    p = sub.add_parser("precompute", help="PRT transfer of a mesh (diffuse vectors or glossy "
                                          "matrices) into a NAME.prt folder, resumable")
    p.add_argument("mesh", help="mesh file (OBJ, PLY, ...)")
    p.add_argument("--type", choices=("diffuse", "glossy"), default="diffuse")
    p.add_argument("--order", type=int, default=5,
                   help="SH order L = bands, L*L coefficients (default 5 = 25; at most 8)")
    p.add_argument("--material", help="lambert (diffuse, the default), phong:EXPONENT or "
                                      "ward:ALPHA (glossy; default phong:20)")
    p.add_argument("--bounces", type=int, default=0, help="interreflection bounces (default 0)")
    p.add_argument("--samples", type=int, default=1024,
                   help="directions a vertex a pass (default 1024, rounded to strata)")
    p.add_argument("--unshadowed", action="store_true", help="diffuse: no visibility rays")
    p.add_argument("--albedo", type=float, default=None,
                   help="diffuse albedo (default 0.8; glossy: the diffuse part, default 0.2)")
    p.add_argument("--specular", type=float, default=0.8,
                   help="glossy lobe weight ks (default 0.8)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-vertices", type=int, help="vertices a launch (default: from the "
                                                      "device's limits)")
    p.add_argument("-o", "--output", required=True, help="output folder NAME.prt")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_device_option(p)
    add_scale_options(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from ..prt.mesh import load_prt_mesh
    from ..prt.spec import TransferSpec
    from ..prt.storage import precompute_to_folder
    from ..prt.transfer import TransferTooLarge
    from . import UsageError

    out = Path(args.output)
    if out.suffix != ".prt":
        raise UsageError(f"-o {args.output}: the output must be a folder named NAME.prt")
    if args.batch_vertices is not None and args.batch_vertices < 1:
        raise UsageError(f"--batch-vertices must be >= 1, got {args.batch_vertices}")
    glossy = args.type == "glossy"
    try:
        spec = TransferSpec(kind=args.type, order=args.order, shadowed=not args.unshadowed,
                            bounces=args.bounces, samples=args.samples,
                            material=args.material or ("phong:20" if glossy else "lambert"),
                            albedo=args.albedo if args.albedo is not None else (0.2 if glossy
                                                                                 else 0.8),
                            specular=args.specular, seed=args.seed)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        mesh = load_prt_mesh(args.mesh)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    quiet = args.quiet or args.json
    bar = Progress(f"precompute {Path(args.mesh).name}", 1, " vertex-passes", enabled=not quiet)
    tasks = TaskLine()

    def progress(done, total):
        bar.total = float(total)
        bar.update(done, tasks.text)

    def log(text):  # resuming or discarding a partial run is worth saying even with --quiet
        print(text, file=sys.stderr)
    if wants_cluster(args):
        from ..distributed.prt import DaskBlockExecutor

        with cluster_from_args(args) as cluster:
            try:
                path = precompute_to_folder(None, mesh, spec, out,
                                            batch_vertices=args.batch_vertices,
                                            progress=progress, log=log,
                                            executor=DaskBlockExecutor(cluster, tasks))
            except TransferTooLarge as exc:
                raise UsageError(str(exc)) from None
    else:
        rt = get_runtime(args.device)
        try:
            path = precompute_to_folder(rt, mesh, spec, out, batch_vertices=args.batch_vertices,
                                        progress=progress, log=log)
        except TransferTooLarge as exc:
            raise UsageError(str(exc)) from None
        finally:
            rt.close()
    meta = json.loads((path / "meta.json").read_text())
    summary = {"output": str(path), "mesh": str(args.mesh), "vertices": mesh.n_vertices,
               "type": spec.kind, "order": spec.order, "coefficients": spec.n_coeffs,
               "material": spec.material, "samples": spec.n_dirs, "bounces": spec.bounces,
               "seconds": meta["timings"]["seconds_this_run"], "rays": meta["rays_this_run"],
               "device": meta["device"]}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{Path(args.mesh).name}: {mesh.n_vertices:,} vertices, {spec.kind} order "
              f"{spec.order} ({spec.n_coeffs} coefficients), {spec.n_dirs} directions, "
              f"{spec.bounces} bounces on {meta['device']}")
        print(f"  {summary['seconds']:.2f} s this run, {summary['rays']:,} rays; wrote {path}")
    return 0


def main(argv=None) -> int:
    """Run this command alone, as ``python -m pyclrender.cli.precompute`` (the tests' subprocesses do),
    with the CLI's own error handling and exit codes."""
    from . import main as cli_main

    return cli_main(["precompute"] + list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
