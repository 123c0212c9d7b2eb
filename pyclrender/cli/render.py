"""``pyclrender render SCENE``: path-trace a built-in scene or a scene file to EXR and PNG."""
from __future__ import annotations

import json
from pathlib import Path

from ..device import get_runtime
from ..imageio import write_exr, write_png
from .progress import Progress


def register(sub, add_device_option) -> None:
    p = sub.add_parser("render", help="path-trace a scene to OpenEXR (all buffers) and a PNG preview")
    p.add_argument("scene", help="a built-in scene name (see --list) or a .toml / Mitsuba .xml file")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--spp", type=int, help="samples per pixel (default 64)")
    budget.add_argument("--time", type=float, metavar="SECONDS", help="render for this long")
    p.add_argument("--width", type=int, help="image width (default: the scene's)")
    p.add_argument("--height", type=int, help="image height (default: the scene's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-depth", type=int, default=64, help="bounces at most (default 64)")
    p.add_argument("--exposure", type=float, default=0.0, help="PNG preview exposure in stops")
    p.add_argument("-o", "--output", default="render.exr", help="output EXR (PNG beside it)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_device_option(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from ..integrators.pathtracer import PathTracer
    from ..scene import load_scene
    from . import UsageError

    out = Path(args.output)
    if out.suffix.lower() != ".exr":
        raise UsageError(f"-o {args.output}: the output must be an .exr file")
    for name in ("spp", "width", "height"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise UsageError(f"--{name} must be >= 1, got {v}")
    if args.time is not None and not args.time > 0:
        raise UsageError(f"--time must be > 0 seconds, got {args.time}")
    scene = load_scene(args.scene)
    if args.width or args.height:
        cam = scene.camera
        w = args.width or max(1, round(args.height * cam.aspect))
        h = args.height or max(1, round(args.width / cam.aspect))
        scene = scene.with_resolution(w, h)
    rt = get_runtime(args.device)
    try:
        pt = PathTracer(rt, scene, seed=args.seed, max_depth=args.max_depth)
        spp = args.spp if args.spp is not None else (None if args.time else 64)
        bar = Progress(f"render {scene.name}", spp or args.time, " spp" if spp else " s",
                       enabled=not (args.quiet or args.json))
        if spp:
            result = pt.run(spp=spp, progress=lambda d, t: bar.update(d))
        else:
            result = pt.run(seconds=args.time,
                            progress=lambda d, t: bar.update(min(t, args.time), f"{d} spp"))
    finally:
        rt.close()
    meta = {"scene": scene.name, "spp": result.spp, "seed": result.seed, "device": result.device,
            "seconds": f"{result.seconds:.3f}", "rays": result.rays, "integrator": "path",
            "max_depth": args.max_depth}
    write_exr(out, result.layers, meta)
    png = out.with_suffix(".png")
    write_png(png, result.layers["beauty"], exposure=args.exposure)
    summary = {"scene": scene.name, "resolution": [scene.camera.width, scene.camera.height],
               "triangles": scene.n_triangles, "spp": result.spp, "seconds": result.seconds,
               "rays": result.rays, "mrays_per_s": result.rays_per_second / 1e6,
               "device": result.device, "exr": str(out), "png": str(png)}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{scene.name}: {summary['resolution'][0]}x{summary['resolution'][1]}, "
              f"{scene.n_triangles:,} triangles, {result.spp} spp in {result.seconds:.2f} s "
              f"on {result.device}")
        print(f"  {result.rays:,} rays, {summary['mrays_per_s']:.2f} Mrays/s")
        print(f"  wrote {out} (layers: {', '.join(result.layers)}) and {png}")
    return 0
