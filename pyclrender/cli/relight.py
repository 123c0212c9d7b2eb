"""``pyclrender relight NAME.prt --env MAP -o out.exr``: an image of stored transfer, relit.

One frame of a :class:`~pyclrender.relight.session.RelightSession` (the viewer's and ``bench
relight``'s engine): exit radiance and the image by the kernels of ``kernels/relight.cl``.
``NAME.cpca`` (from ``pyclrender compress``) is relit from its compressed form: the lighting is
projected once per cluster, then every vertex sums its cluster's projections by its coefficients.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..device import get_runtime


def register(sub, add_device_option) -> None:
    p = sub.add_parser("relight", help="relight a NAME.prt or NAME.cpca folder under an "
                                       "environment (EXR+PNG), or a NAME.dti animation under "
                                       "lights (EXR+PNG a frame)")
    p.add_argument("prt", help="a NAME.prt folder made by `pyclrender precompute`, a NAME.cpca "
                               "folder made by `pyclrender compress`, or a NAME.dti folder made "
                               "by `pyclrender precompute-animation`")
    p.add_argument("--env",
                   help="lat-long environment map (.exr, .hdr) or constant:R,G,B (.prt, .cpca)")
    p.add_argument("--light", action="append", metavar="KIND:key=value:...",
                   help="NAME.dti: a run-time light (repeatable), e.g. point:pos=0,0.8,0:"
                        "color=2,2,2 or spot:pos=..:dir=..:cone=40:color=.. or area:pos=..:"
                        "dir=..:size=0.5,0.5:color=.. (docs/scene-format.md)")
    p.add_argument("--lights", action="append", metavar="FILE.toml",
                   help="NAME.dti: [[light]] tables, with keyframes if wanted (repeatable)")
    p.add_argument("--frames", metavar="A:B", help="NAME.dti: frames A..B inclusive (default all)")
    p.add_argument("--rotate", type=float, default=0.0,
                   help="turn the environment about +y (up) by DEG degrees")
    p.add_argument("--camera", help="eye_x,eye_y,eye_z:target_x,target_y,target_z "
                                    "(default: the mesh framed from +z)")
    p.add_argument("--up", default="0,1,0", help="camera up vector (default 0,1,0)")
    p.add_argument("--fov", type=float, default=40.0, help="vertical field of view, degrees")
    p.add_argument("--width", type=int, default=512)
    p.add_argument("--height", type=int, default=512)
    p.add_argument("--mesh", help="refuse unless the transfer was computed for this mesh file")
    p.add_argument("--exposure", type=float, default=0.0, help="PNG preview exposure in stops")
    p.add_argument("-o", "--output", help="output EXR, PNG beside it (default relit.exr); for a "
                                          "NAME.dti, a folder of frames (default relit/)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_device_option(p)
    p.set_defaults(run=run)


def _vector(text: str, what: str):
    from . import UsageError
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3 or not all(math.isfinite(x) for x in v):
        raise UsageError(f"{what} {text!r}: expected three numbers x,y,z")
    return tuple(v)


def run(args) -> int:
    from ..imageio import write_exr, write_png
    from ..prt.lighting import parse_environment
    from ..prt.mesh import load_prt_mesh
    from ..relight.session import RelightSession
    from ..prt.compressed import CompressedFileError, load_compressed
    from ..prt.storage import TransferFileError, load_transfer
    from ..scene.camera import Camera, framing_camera
    from ..scene.errors import SceneError
    from . import UsageError

    if Path(args.prt).suffix == ".dti":
        from .animation import run_relight
        return run_relight(args)
    if args.env is None:
        raise UsageError(f"{args.prt}: --env is required to relight PRT transfer")
    if args.light or args.lights or args.frames:
        raise UsageError(f"{args.prt}: --light, --lights and --frames are for a NAME.dti")
    out = Path(args.output or "relit.exr")
    if out.suffix.lower() != ".exr":
        raise UsageError(f"-o {args.output}: the output must be an .exr file")
    for name in ("width", "height"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if not math.isfinite(args.rotate):
        raise UsageError(f"--rotate must be a finite number of degrees, got {args.rotate}")
    try:
        mesh = load_prt_mesh(args.mesh) if args.mesh else None
        compressed = Path(args.prt).suffix == ".cpca"
        if compressed:
            data = load_compressed(args.prt)
            if mesh is not None and mesh.digest() != data.meta["source"]["mesh_hash"]:
                raise CompressedFileError(f"{args.prt}: compressed from transfer of another mesh, "
                                          f"not {args.mesh}")
        else:
            data = load_transfer(args.prt, mesh=mesh)
        kind = data.meta["source"]["type"] if compressed else data.meta["type"]
        order = data.spec.order
        light, env_name = parse_environment(args.env, order)
    except (TransferFileError, CompressedFileError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    up = _vector(args.up, "--up")
    try:
        if args.camera:
            parts = args.camera.split(":")
            if len(parts) != 2:
                raise UsageError(f"--camera {args.camera!r}: expected eye_x,eye_y,eye_z:"
                                 "target_x,target_y,target_z")
            camera = Camera(_vector(parts[0], "--camera eye"), _vector(parts[1], "--camera target"),
                            up, args.fov, args.width, args.height)
        else:
            camera = framing_camera(data.mesh.vertices, args.fov, args.width, args.height, up)
    except SceneError as exc:
        raise UsageError(str(exc)) from None
    rt = get_runtime(args.device)
    try:
        import time
        t0 = time.perf_counter()
        session = RelightSession(rt, data, camera)
        frame = session.frame(light, rotation_deg=args.rotate, rgba=False, linear=True)
        layers = frame.layers()
        seconds = time.perf_counter() - t0
    finally:
        rt.close()
    meta = {"prt": str(args.prt), "env": env_name, "rotate_deg": args.rotate,
            "type": kind, "order": order, "device": rt.name, "compressed": str(compressed),
            "seconds": f"{seconds:.3f}"}
    write_exr(out, layers, meta)
    png = out.with_suffix(".png")
    write_png(png, layers["beauty"], exposure=args.exposure)
    summary = {"exr": str(out), "png": str(png), "resolution": [camera.width, camera.height],
               "type": kind, "order": order, "env": env_name, "compressed": compressed,
               "seconds": seconds, "device": rt.name,
               "open_seconds": session.open_seconds, "camera_seconds": session.camera_seconds,
               "frame_ms": frame.timings["total_ms"],
               "coverage": float(layers["alpha"][..., 0].mean())}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{Path(args.prt).name}: {kind} order {order} under {env_name}, "
              f"{camera.width}x{camera.height} in {seconds:.2f} s on {rt.name}")
        print(f"  wrote {out} (layers: {', '.join(layers)}) and {png}")
    return 0


def main(argv=None) -> int:
    """Run this command alone, as ``python -m pyclrender.cli.relight`` (the tests' subprocesses do),
    with the CLI's own error handling and exit codes."""
    from . import main as cli_main

    return cli_main(["relight"] + list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
