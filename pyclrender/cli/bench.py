"""``pyclrender bench WHAT``: benchmarks (medians of repeated runs on the chosen device)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..device import get_runtime


def register(sub, add_device_option) -> None:
    p = sub.add_parser("bench", help="benchmarks: samples or rays per second, medians of runs")
    bsub = p.add_subparsers(dest="bench", metavar="WHAT")
    bsub.required = True

    k = bsub.add_parser("kernels", help="samples/s of the RNG, GGX sampling and SH evaluation")
    add_device_option(k)
    k.add_argument("-n", type=int, default=1 << 20, help="items per launch (default 2^20)")
    k.add_argument("--repeats", type=int, default=7, help="timed runs; the median is reported")
    k.add_argument("--json", action="store_true")
    k.set_defaults(run=run_kernels)

    r = bsub.add_parser("render", help="path-tracer samples/s on each built-in scene")
    add_device_option(r)
    r.add_argument("--size", type=int, default=128, help="image width and height (default 128)")
    r.add_argument("--spp", type=int, default=16, help="samples per pixel a run (default 16)")
    r.add_argument("--repeats", type=int, default=3)
    r.add_argument("--xml", action="append", default=[], metavar="FILE",
                   help="also a Mitsuba scene file, and Mitsuba 3 on it when installed "
                        "(repeatable)")
    r.add_argument("--no-builtin", action="store_true", help="only the --xml scenes")
    r.add_argument("--out", metavar="DIR", help="write DIR/render.csv")
    r.add_argument("--json", action="store_true")
    r.set_defaults(run=run_render)

    y = bsub.add_parser("rays", help="rays/s of our BVH traversal and of Embree on the horse mesh")
    add_device_option(y)
    y.add_argument("--mesh", help="mesh file (default: ../shared/data/meshes/horse.ply)")
    y.add_argument("--rays", type=int, default=1 << 20, help="rays a query (default 2^20)")
    y.add_argument("--repeats", type=int, default=5)
    y.add_argument("--out", metavar="DIR", help="write DIR/rays.csv")
    y.add_argument("--json", action="store_true")
    y.set_defaults(run=run_rays)

    from . import bench_glossy
    bench_glossy.add_parser(bsub, add_device_option)

    q = bsub.add_parser("prt", help="PRT precompute time and rays/s on the horse and bunny")
    add_device_option(q)
    q.add_argument("--mesh", action="append", default=[], metavar="FILE",
                   help="mesh to time (repeatable; default: the shared horse and bunny)")
    q.add_argument("--orders", default="4,5,6", help="SH orders (bands), comma-separated")
    q.add_argument("--samples", type=int, default=1024, help="directions per vertex")
    q.add_argument("--bounces", type=int, default=0)
    q.add_argument("--out", metavar="DIR", help="write DIR/prt.csv")
    q.add_argument("--json", action="store_true")
    q.set_defaults(run=run_prt)

    e = bsub.add_parser("relight", help="ms a relit frame (rotating environment) and a camera "
                                        "move: diffuse, glossy and LPCA-compressed glossy")
    add_device_option(e)
    e.add_argument("--mesh", help="mesh file (default: ../shared/data/meshes/horse.ply)")
    e.add_argument("--env", help="environment map or constant:R,G,B (default: "
                                 "../shared/data/envmaps/noon_grass_1k.hdr)")
    e.add_argument("--sizes", default="640x360,1280x720", help="WxH,... (default 640x360,1280x720)")
    e.add_argument("--order", type=int, default=5, help="SH order (bands) of the transfer")
    e.add_argument("--samples", type=int, default=256, help="transfer directions a vertex")
    e.add_argument("--clusters", type=int, default=256, help="LPCA k (default 256)")
    e.add_argument("--components", type=int, default=8, help="LPCA n (default 8)")
    e.add_argument("--lpca-iter", type=int, default=3,
                   help="LPCA iterations at most when compressing on first use (default 3, to "
                        "keep the first run in minutes)")
    e.add_argument("--lpca-init", default="random", help="LPCA seeding on first use (default "
                                                         "random: k-means++-style seeding of "
                                                         "k = 256 takes much longer)")
    e.add_argument("--frames", type=int, default=30, help="timed frames (median reported)")
    e.add_argument("--moves", type=int, default=3, help="timed camera moves (median reported)")
    e.add_argument("--no-fold", action="store_true",
                   help="glossy .prt: b . (M l) every frame instead of b folded into M per camera")
    e.add_argument("--cache", metavar="DIR", help="transfer and compression cache (default "
                                                  "~/.cache/pyclrender/relight)")
    e.add_argument("--out", metavar="DIR", help="write DIR/relight.csv")
    e.add_argument("--json", action="store_true")
    e.set_defaults(run=run_relight)

    _register_dti(bsub, add_device_option)
    add_scale_parser(bsub, add_device_option)

    c = bsub.add_parser("lpca", help="SortCluster-LPCA vs brute force, and seeding")
    add_device_option(c)
    c.add_argument("--clusters", type=int, default=32, help="k (default 32)")
    c.add_argument("--components", type=int, default=6, help="n (default 6)")
    c.add_argument("--seeds", type=int, default=5,
                   help="seeds per init in seeding.csv (0: no seeding table)")
    c.add_argument("--prt", action="append", default=[], metavar="NAME.prt",
                   help="also benchmark this precomputed transfer, one vector a vertex "
                        "(repeatable); --no-synthetic to leave the synthetic set out")
    c.add_argument("--no-synthetic", action="store_true")
    c.add_argument("--inits", default="random,kmeans++,sortmeans++R1,sortmeans++R2",
                   help="seedings to compare (comma-separated)")
    c.add_argument("--max-iter", type=int, default=100, help="LPCA iterations at most")
    c.add_argument("--vectors", type=int, default=20000, help="synthetic set size (default 20000)")
    c.add_argument("--dim", type=int, default=128, help="synthetic set dimension (default 128)")
    c.add_argument("--quick", action="store_true", help="a small synthetic set (4000 x 64)")
    c.add_argument("--no-device", action="store_true",
                   help="numpy bounds instead of the OpenCL kernel")
    c.add_argument("--out", metavar="DIR", help="write DIR/lpca.csv and DIR/seeding.csv")
    c.add_argument("--json", action="store_true")
    c.set_defaults(run=run_lpca)


def _register_dti(bsub, add_device_option) -> None:
    t = bsub.add_parser("dti", help="animation relighting: adaptive precompute at several "
                                    "explored fractions against the dense tensor and the path "
                                    "tracer (DIR/dti.csv, DIR/dti.png)")
    add_device_option(t)
    t.add_argument("scene", nargs="?", default="cornell-animated",
                   help="an animated scene (default cornell-animated)")
    t.add_argument("--quick", action="store_true",
                   help="64x36, 512 gathers, 8 frames, explore 1/3/10%% (minutes on 2 cores); "
                        "default 96x54, 1024 gathers, 12 frames, explore 1/3%%")
    t.add_argument("--width", type=int)
    t.add_argument("--height", type=int)
    t.add_argument("--gathers", type=int)
    t.add_argument("--frames", metavar="A:B[:STEP]")
    t.add_argument("--explore", metavar="F,F,...", help="explored fractions to run")
    t.add_argument("--out", metavar="DIR", default="bench-dti",
                   help="write DIR/dti.csv, DIR/dti.png; precomputes cached in DIR/cache")
    t.add_argument("--json", action="store_true")
    t.set_defaults(run=run_dti)


def run_dti(args) -> int:
    from ..benchmarks.dti import COLUMNS, bench_dti
    from . import UsageError

    over = {k: getattr(args, k) for k in ("width", "height", "gathers", "frames")
            if getattr(args, k) is not None}
    for k in ("width", "height", "gathers"):
        if k in over and over[k] < 1:
            raise UsageError(f"--{k} must be >= 1, got {over[k]}")
    if args.explore:
        try:
            over["explore"] = [float(x) for x in args.explore.split(",")]
        except ValueError:
            raise UsageError(f"--explore {args.explore!r}: expected fractions F,F,...") from None
        if not all(0 < x <= 1 for x in over["explore"]):
            raise UsageError(f"--explore {args.explore!r}: fractions must be in (0, 1]")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rt = get_runtime(args.device)
    try:
        rows = bench_dti(rt, args.scene, out, quick=args.quick, overrides=over,
                         log=(lambda m: None) if args.json else print)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    finally:
        rt.close()
    return _report(rows, COLUMNS, args, "dti", "animation relighting (DTI)")


def add_scale_parser(bsub, add_device_option) -> None:
    s = bsub.add_parser("scale", help="the horse's glossy precompute and an LPCA fit on 1 and 2 "
                                      "Dask workers against the plain run (needs the dask extra)")
    add_device_option(s)
    s.add_argument("--mesh", help="mesh file (default: ../shared/data/meshes/horse.ply)")
    s.add_argument("--workers", default="1,2", help="worker counts, comma-separated (default 1,2)")
    s.add_argument("--cores", type=int, default=1,
                   help="PoCL threads of each worker and of the plain run (default 1)")
    s.add_argument("--order", type=int, default=5, help="SH order of the glossy transfer")
    s.add_argument("--samples", type=int, default=1024, help="directions a vertex (default 1024)")
    s.add_argument("--clusters", type=int, default=128, help="LPCA k (default 128)")
    s.add_argument("--components", type=int, default=8, help="LPCA n (default 8)")
    s.add_argument("--iters", type=int, default=8, help="LPCA iterations (default 8, tol 0)")
    s.add_argument("--init", default="random", help="LPCA seeding (default random: the seeding "
                                                    "runs on the driver alone)")
    s.add_argument("--out", metavar="DIR", help="write DIR/scale.csv")
    s.add_argument("--json", action="store_true")
    s.set_defaults(run=run_scale)


def run_scale(args) -> int:
    import tempfile

    from ..benchmarks.scale import COLUMNS, bench_scale
    from ..distributed.cluster import DistributedError, require_dask
    from . import UsageError
    try:
        require_dask("bench scale")
    except DistributedError as exc:
        raise UsageError(str(exc)) from None
    try:
        workers = [int(w) for w in args.workers.split(",")]
    except ValueError:
        raise UsageError(f"--workers {args.workers!r}: expected counts like 1,2") from None
    if 1 not in workers or min(workers) < 1:
        raise UsageError(f"--workers {args.workers}: counts >= 1, including 1 (the speedup's "
                         "base)")
    _positive(cores=args.cores, order=args.order, samples=args.samples, clusters=args.clusters,
              components=args.components, iters=args.iters)
    mesh = Path(args.mesh) if args.mesh else default_mesh()
    if mesh is None or not mesh.is_file():
        raise UsageError(f"mesh {args.mesh or 'horse.ply'} not found: pass --mesh FILE (the "
                         "default is ../shared/data/meshes/horse.ply from the project root)")
    with tempfile.TemporaryDirectory(prefix="pyclrender-scale-") as work:
        rows = bench_scale(mesh, Path(work), workers, order=args.order, samples=args.samples,
                           clusters=args.clusters, components=args.components, iters=args.iters,
                           init=args.init, cores=args.cores, device=args.device,
                           progress=lambda s: print(s, file=sys.stderr, flush=True))
    return _report(rows, COLUMNS, args, "scale", f"scale-out on Dask ({mesh.name}; bytes "
                                                 "identical across runs)")


def shared_data(*parts: str):
    """A file of ../shared/data beside the project root: from the working directory, else from
    the source tree of an editable install; None when neither has it."""
    here = Path(__file__).resolve().parents[2]
    for root in (Path.cwd(), here):
        path = root.joinpath("..", "shared", "data", *parts)
        if path.is_file():
            return path
    return None


def default_mesh():
    return shared_data("meshes", "horse.ply")


def _positive(**values) -> None:
    from . import UsageError
    for name, v in values.items():
        if v < 1:
            raise UsageError(f"--{name} must be >= 1, got {v}")


def _report(rows, columns, args, name: str, title: str) -> int:
    from ..benchmarks.csvout import ensure_dir, format_table, write_csv
    if args.out:
        path = Path(ensure_dir(args.out)) / f"{name}.csv"
        write_csv(path, rows, columns)
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        print(title)
        print(format_table(rows, columns), end="")
        if args.out:
            print(f"wrote {path}")
    return 0


def run_kernels(args) -> int:
    from ..benchmarks.kernels import run_kernel_benches
    _positive(n=args.n, repeats=args.repeats)
    rt = get_runtime(args.device)
    try:
        n = min(args.n, 4096) if rt.oclgrind else args.n
        rows = run_kernel_benches(rt, n, args.repeats)
    finally:
        rt.close()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"bench kernels on {rows[0]['device']}: n = {n:,} per launch, median of {args.repeats}")
    print(f"  {'kernel':<34} {'median':>10} {'samples/s':>14}")
    for r in rows:
        print(f"  {r['kernel']:<34} {r['median_s'] * 1e3:>8.2f}ms {r['samples_per_s']:>14,.0f}")
    return 0


def run_render(args) -> int:
    from ..benchmarks.render import COLUMNS, bench_render
    _positive(size=args.size, spp=args.spp, repeats=args.repeats)
    rt = get_runtime(args.device)
    try:
        rows = bench_render(rt, args.size, args.spp, args.repeats, args.xml,
                            not args.no_builtin)
    finally:
        rt.close()
    return _report(rows, COLUMNS, args, "render",
                   f"bench render on {rt.name}: {args.size}x{args.size}, {args.spp} spp, "
                   f"median of {args.repeats}")


def run_rays(args) -> int:
    from ..accel.raybench import COLUMNS, bench_rays
    from . import UsageError
    _positive(rays=args.rays, repeats=args.repeats)
    mesh = Path(args.mesh) if args.mesh else default_mesh()
    if mesh is None or not mesh.is_file():
        raise UsageError(f"mesh {mesh or 'horse.ply'} not found: pass --mesh FILE "
                         "(the default is ../shared/data/meshes/horse.ply from the project root)")
    rt = get_runtime(args.device)
    try:
        rows = bench_rays(rt, mesh, args.rays, args.repeats)
    finally:
        rt.close()
    return _report(rows, COLUMNS, args, "rays",
                   f"bench rays on {rt.name} vs Embree: {mesh.name}, {args.rays:,} rays a query, "
                   f"median of {args.repeats}")


def run_lpca(args) -> int:
    import sys

    from ..benchmarks.csvout import ensure_dir, format_table, write_csv
    from ..benchmarks.lpca import LPCA_COLUMNS, SEEDING_COLUMNS, bench_lpca, default_datasets
    from ..compression.bench import SEEDINGS
    from . import UsageError
    _positive(clusters=args.clusters, components=args.components, vectors=args.vectors,
              dim=args.dim, max_iter=args.max_iter)
    if args.seeds < 0:
        raise UsageError(f"--seeds must be >= 0, got {args.seeds}")
    inits = [i.strip() for i in args.inits.split(",") if i.strip()]
    unknown = [i for i in inits if i not in SEEDINGS]
    if unknown or not inits:
        raise UsageError(f"--inits: unknown {unknown or inits}; choose from {', '.join(SEEDINGS)}")
    datasets = [] if args.no_synthetic else default_datasets(args.quick, args.vectors, args.dim)
    for path in args.prt:
        from ..benchmarks.lpca import prt_dataset
        datasets.append(prt_dataset(path))
    if not datasets:
        raise UsageError("no data set: drop --no-synthetic or give --prt NAME.prt")
    out = Path(ensure_dir(args.out)) if args.out else None

    def lpca_done(rows):  # written before the seeding runs, which take longer
        if out is not None:
            write_csv(out / "lpca.csv", rows, LPCA_COLUMNS)

    rt = None if args.no_device else get_runtime(args.device)
    try:
        lpca, seeding = bench_lpca(rt, datasets, args.clusters, args.components,
                                   seeds=range(args.seeds), inits=inits, max_iter=args.max_iter,
                                   progress=lambda m: print(m, file=sys.stderr, flush=True),
                                   lpca_done=lpca_done)
    finally:
        if rt is not None:
            rt.close()
    if out is not None:
        write_csv(out / "seeding.csv", seeding, SEEDING_COLUMNS)
    from ..compression.blas import blas_info
    blas = blas_info()
    if args.json:
        print(json.dumps({"lpca": lpca, "seeding": seeding, "blas": blas}, indent=2))
        return 0
    where = rt.name if rt is not None else "numpy bounds"
    env = ", ".join(f"{k}={v}" for k, v in blas["env"].items() if v is not None) or "none set"
    print(f"bench lpca ({where}): classification, brute ({blas['blas']} {blas['version']}, "
          f"{blas['threads']} threads, {blas['architecture']}; environment: {env}) "
          "vs SortCluster")
    print(format_table(lpca, LPCA_COLUMNS), end="")
    print("seeding (final phi per seed)")
    print(format_table(seeding, SEEDING_COLUMNS), end="")
    if args.out:
        print(f"wrote {out / 'lpca.csv'} and {out / 'seeding.csv'}")
    return 0


def run_prt(args) -> int:
    import sys

    from ..benchmarks.prt import COLUMNS, bench_prt
    from . import UsageError
    _positive(samples=args.samples)
    try:
        orders = [int(o) for o in args.orders.split(",")]
    except ValueError:
        raise UsageError(f"--orders {args.orders!r}: expected integers like 4,5,6") from None
    meshes = [Path(m) for m in args.mesh] or [shared_data("meshes", "horse.ply"),
                                                shared_data("meshes", "stanford-bunny.obj")]
    if any(m is None or not m.is_file() for m in meshes):
        raise UsageError("mesh not found: pass --mesh FILE (the default is the horse and bunny "
                         "of ../shared/data/meshes beside the project root)")
    rt = get_runtime(args.device)
    try:
        rows = bench_prt(rt, meshes, orders=orders, samples=args.samples, bounces=args.bounces,
                         progress=lambda m: print(m, file=sys.stderr, flush=True))
    finally:
        rt.close()
    return _report(rows, COLUMNS, args, "prt",
                   f"bench prt on {rt.name}: {args.samples} directions a vertex, "
                   f"{args.bounces} bounces")


def _sizes(text: str) -> list:
    from . import UsageError
    out = []
    for part in text.split(","):
        w, _, h = part.strip().lower().partition("x")
        try:
            size = (int(w), int(h))
        except ValueError:
            raise UsageError(f"--sizes {text!r}: expected WxH,... like 640x360") from None
        if min(size) < 1 or max(size) > 16384:
            raise UsageError(f"--sizes {text!r}: {part.strip()} is outside 1..16384")
        out.append(size)
    return out


def run_relight(args) -> int:
    import sys
    import time

    from ..benchmarks.relight import COLUMNS, bench_relight, cache_dir
    from ..compression.seeding import INITS
    from ..prt.lighting import parse_environment
    from ..prt.spec import MAX_ORDER
    from . import UsageError
    _positive(samples=args.samples, clusters=args.clusters, components=args.components,
              frames=args.frames, moves=args.moves, **{"lpca-iter": args.lpca_iter})
    if not 1 <= args.order <= MAX_ORDER:
        raise UsageError(f"--order must be in 1..{MAX_ORDER}, got {args.order}")
    if args.lpca_init not in INITS:
        raise UsageError(f"--lpca-init {args.lpca_init!r}: expected one of {list(INITS)}")
    sizes = _sizes(args.sizes)
    mesh = Path(args.mesh) if args.mesh else default_mesh()
    if mesh is None or not mesh.is_file():
        raise UsageError(f"mesh {mesh or 'horse.ply'} not found: pass --mesh FILE (the default "
                         "is ../shared/data/meshes/horse.ply from the project root)")
    env = args.env or shared_data("envmaps", "noon_grass_1k.hdr") or "constant:1,1,1"
    try:
        light, env_name = parse_environment(str(env), 8)   # once; each order takes its head
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    cache = Path(args.cache) if args.cache else cache_dir()
    rt = get_runtime(args.device)
    t0 = time.perf_counter()
    try:
        rows = bench_relight(rt, mesh, lambda order: light[:order * order], sizes,
                             order=args.order, samples=args.samples, clusters=args.clusters,
                             components=args.components, lpca_iter=args.lpca_iter,
                             lpca_init=args.lpca_init, frames=args.frames, moves=args.moves,
                             fold=not args.no_fold, cache=cache,
                             progress=lambda m: print(m, file=sys.stderr, flush=True))
    finally:
        rt.close()
    fold = "b(wo) folded into M per camera" if not args.no_fold else "b . (M l) every frame"
    return _report(rows, COLUMNS, args, "relight",
                   f"bench relight on {rt.name}: {mesh.name} under {env_name} turning, "
                   f"median of {args.frames} frames, {args.moves} camera moves; glossy {fold}; "
                   f"cache {cache}; {time.perf_counter() - t0:.0f} s in all")
