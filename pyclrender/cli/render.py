"""``pyclrender render SCENE``: render a built-in scene or a scene file to EXR and PNG.

``--integrator path`` (the default) path-traces everything; ``mc``, ``shrc`` and ``sdrc`` estimate
the glossy term by that method and everything else by the path tracer, as ``bench glossy``
composes them (:mod:`pyclrender.glossy.compose`).
"""
from __future__ import annotations

import json
from pathlib import Path

from ..device import get_runtime
from ..imageio import write_exr, write_png
from .progress import Progress


def register(sub, add_device_option) -> None:
    p = sub.add_parser("render", help="render a scene to OpenEXR (all buffers) and a PNG preview")
    p.add_argument("scene", nargs="?",
                   help="a built-in scene name (see --list) or a .toml / Mitsuba .xml file")
    p.add_argument("--list", action="store_true", help="list the built-in scenes and exit")
    p.add_argument("--integrator", default="path", choices=("path", "mc", "shrc", "sdrc"),
                   help="path (default): path tracing; mc, shrc, sdrc: the glossy term by that "
                        "method, everything else by the path tracer")
    p.add_argument("--effort", type=float, metavar="E",
                   help="the glossy method's quality parameter (mc: rays a pixel; shrc: 64 E "
                        "seed rays a record; sdrc: 8 E directions a record; default 8)")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--spp", type=int, help="samples per pixel (default 64)")
    budget.add_argument("--time", type=float, metavar="SECONDS", help="render for this long")
    p.add_argument("--width", type=int, help="image width (default: the scene's)")
    p.add_argument("--height", type=int, help="image height (default: the scene's)")
    p.add_argument("--frame", type=float, metavar="T",
                   help="render frame T of an animated scene (keyframes interpolated; default: "
                        "the first frame)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-depth", type=int,
                   help="bounces at most (default: the scene file's integrator, else 64)")
    p.add_argument("-D", dest="define", action="append", default=[], metavar="NAME=VALUE",
                   help="a Mitsuba scene parameter ($NAME), overriding its <default>; repeatable")
    p.add_argument("--exposure", type=float, default=0.0, help="PNG preview exposure in stops")
    p.add_argument("-o", "--output", default="render.exr", help="output EXR (PNG beside it)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_device_option(p)
    p.set_defaults(run=run)


def list_scenes() -> int:
    from ..scene.builtin import describe_builtin_scene, list_builtin_scenes

    names = list_builtin_scenes()
    width = max(map(len, names))
    for name in names:
        print(f"{name:<{width}}  {describe_builtin_scene(name)}")
    return 0


def scene_parameters(defines: list, scene: str) -> dict:
    """``-D name=value`` options as a dict (Mitsuba's command-line convention)."""
    from . import UsageError

    out = {}
    for d in defines:
        name, eq, value = d.partition("=")
        if not eq or not name.isidentifier():
            raise UsageError(f"-D {d}: expected NAME=VALUE")
        out[name] = value
    if out and not str(scene).lower().endswith(".xml"):
        raise UsageError(f"-D {defines[0]}: parameters apply to Mitsuba .xml scenes only")
    return out


def run(args) -> int:
    from ..glossy.compose import check_integrator, exr_metadata, render_with
    from ..scene import load_scene
    from . import UsageError

    if args.list:
        return list_scenes()
    if args.scene is None:
        raise UsageError("render: give a SCENE (a built-in name from `pyclrender render --list`, "
                         "or a .toml / .xml file)")
    out = Path(args.output)
    if out.suffix.lower() != ".exr":
        raise UsageError(f"-o {args.output}: the output must be an .exr file")
    for name in ("spp", "width", "height"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise UsageError(f"--{name} must be >= 1, got {v}")
    if args.time is not None and not args.time > 0:
        raise UsageError(f"--time must be > 0 seconds, got {args.time}")
    if args.max_depth is not None and args.max_depth < 0:
        raise UsageError(f"--max-depth must be >= 0, got {args.max_depth}")
    scene = load_scene(args.scene, **scene_parameters(args.define, args.scene))
    if args.max_depth is None:
        args.max_depth = scene.max_depth if scene.max_depth is not None else 64
    if args.spp is None and args.time is None and scene.spp is not None:
        args.spp = scene.spp
    try:
        check_integrator(args.integrator, args.effort, args.max_depth)
    except ValueError as exc:
        raise UsageError(f"--integrator {args.integrator}: {exc}") from None
    frame = None
    if args.frame is not None or scene.animation is not None:
        frame = args.frame if args.frame is not None else scene.animation.start
        scene = scene.at_frame(frame)   # a SceneError names the frame range
    if args.width or args.height:
        cam = scene.camera
        w = args.width or max(1, round(args.height * cam.aspect))
        h = args.height or max(1, round(args.width / cam.aspect))
        scene = scene.with_resolution(w, h)
    rt = get_runtime(args.device)
    try:
        spp = args.spp if args.spp is not None else (None if args.time else 64)
        bar = Progress(f"render {scene.name}", spp or args.time, " spp" if spp else " s",
                       enabled=not (args.quiet or args.json))
        if spp:
            tick = lambda d, t: bar.update(d)  # noqa: E731
        else:
            tick = lambda d, t: bar.update(min(t, args.time), f"{d} spp")  # noqa: E731
        result = render_with(rt, scene, args.integrator, spp=spp,
                             seconds=None if spp else args.time, effort=args.effort,
                             seed=args.seed, max_depth=args.max_depth, progress=tick)
    finally:
        rt.close()
    meta = {"scene": scene.name, **({"frame": f"{frame:g}"} if frame is not None else {}),
            "spp": result.spp, "seed": result.seed, "device": result.device,
            "seconds": f"{result.seconds:.3f}", "rays": result.rays, **exr_metadata(result)}
    write_exr(out, result.layers, meta)
    png = out.with_suffix(".png")
    write_png(png, result.layers["beauty"], exposure=args.exposure)
    summary = {"scene": scene.name, "frame": frame, "resolution": [scene.camera.width, scene.camera.height],
               "triangles": scene.n_triangles, "integrator": args.integrator, "spp": result.spp,
               "seconds": result.seconds, "rays": result.rays,
               "mrays_per_s": result.rays_per_second / 1e6, "device": result.device,
               "exr": str(out), "png": str(png)}
    if args.integrator != "path":
        summary.update({k: result.metadata[k] for k in ("effort", "parameters", "glossy_seconds",
                                                        "records")})
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
    else:
        at = f" frame {frame:g}" if frame is not None else ""
        print(f"{scene.name}{at}: {summary['resolution'][0]}x{summary['resolution'][1]}, "
              f"{scene.n_triangles:,} triangles, {result.spp} spp in {result.seconds:.2f} s "
              f"on {result.device}")
        if args.integrator != "path":
            params = ", ".join(f"{k}={v}" for k, v in sorted(result.metadata["parameters"].items())
                               if not isinstance(v, (dict, list)))
            print(f"  glossy term by {args.integrator} at effort {result.metadata['effort']:g} "
                  f"in {result.metadata['glossy_seconds']:.2f} s ({params})")
        print(f"  {result.rays:,} rays, {summary['mrays_per_s']:.2f} Mrays/s")
        print(f"  wrote {out} (layers: {', '.join(result.layers)}) and {png}")
    return 0
