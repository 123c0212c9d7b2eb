"""``pyclrender view NAME.prt|NAME.cpca [--env MAP ...]`` or ``pyclrender view NAME.dti
[--light KIND:... ...] [--lights FILE.toml]``: relight in the browser.

A local web server (bound to 127.0.0.1 unless ``--host`` says otherwise) serving one page whose
controls drive a relighting session on the OpenCL device; frames stream to the page as they are
made. For PRT transfer: environment among those named here, rotation, exposure, orbit by
dragging, zoom by the wheel. For an animation's NAME.dti: a timeline (play at the animation's
frame rate, scrub to any precomputed frame) and the lights (add and remove point, spot and area
lights, drag a light's marker in the image plane, edit its position, direction, cone, size,
colour and intensity), starting from ``--light`` / ``--lights`` as in ``relight NAME.dti``.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..device import get_runtime


def register(sub, add_device_option) -> None:
    p = sub.add_parser("view", help="relight a NAME.prt, NAME.cpca or NAME.dti live in the "
                                    "browser")
    p.add_argument("prt", help="a NAME.prt (pyclrender precompute), NAME.cpca (pyclrender "
                               "compress) or NAME.dti (pyclrender precompute-animation) folder")
    p.add_argument("--env", action="append", default=[], metavar="MAP",
                   help="environment map (.hdr, .exr) or constant:R,G,B; repeat to offer "
                        "several (default: constant:1,1,1)")
    p.add_argument("--port", type=int, default=8080, help="TCP port (default 8080; 0: any free)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--light", action="append", metavar="KIND:key=value:...",
                   help="NAME.dti: a starting light (repeatable), e.g. spot:pos=0,0.8,0:"
                        "dir=0,-1,0:cone=40:color=6,5,4 (default: one point light)")
    p.add_argument("--lights", action="append", metavar="FILE.toml",
                   help="NAME.dti: starting lights as [[light]] tables (repeatable)")
    p.add_argument("--width", type=int, help="PRT: image width (default 640; a NAME.dti is "
                                             "shown at its precomputed size)")
    p.add_argument("--height", type=int, help="PRT: image height (default 360)")
    p.add_argument("--fov", type=float, help="PRT: vertical field of view, degrees (default 40)")
    p.add_argument("--up", help="PRT: the mesh's up axis: the camera's up and the orbit's pole "
                                "(default 0,1,0; the shared horse stands along 0,0,1)")
    add_device_option(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from ..prt.compressed import CompressedFileError
    from ..prt.lighting import parse_environment
    from ..prt.storage import TransferFileError
    from ..relight.orbit import framing_camera
    from ..relight.session import RelightSession, load_data
    from ..scene.errors import SceneError
    from ..viewer import Viewer
    from . import UsageError

    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be in 0..65535, got {args.port}")
    kind = Path(args.prt).suffix
    if kind not in (".prt", ".cpca", ".dti"):
        raise UsageError(f"{args.prt}: expected a NAME.prt, NAME.cpca or NAME.dti folder "
                         f"(made by precompute, compress or precompute-animation)")
    if kind == ".dti":
        return run_animation(args)
    if args.light or args.lights:
        raise UsageError(f"{args.prt}: --light and --lights are for a NAME.dti; PRT transfer "
                         f"is lit by --env")
    args.width = 640 if args.width is None else args.width
    args.height = 360 if args.height is None else args.height
    args.fov = 40.0 if args.fov is None else args.fov
    args.up = "0,1,0" if args.up is None else args.up
    for name in ("width", "height"):
        if not 1 <= getattr(args, name) <= 8192:
            raise UsageError(f"--{name} must be in 1..8192, got {getattr(args, name)}")
    try:
        data = load_data(args.prt)
        from .relight import _vector
        up = _vector(args.up, "--up")
        camera = framing_camera(data.mesh.vertices, args.fov, args.width, args.height, up)
        order = data.spec.order
        envs = []
        for text in args.env or ["constant:1,1,1"]:
            light, _ = parse_environment(text, order)
            envs.append((Path(text).name if not text.startswith("constant:") else text, light))
    except (TransferFileError, CompressedFileError, SceneError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    rt = get_runtime(args.device)
    try:
        session = RelightSession(rt, data, camera)
        _serve(Viewer(session, envs), args, f"{Path(args.prt).name} on {rt.name}")
    finally:
        rt.close()
    return 0


def run_animation(args) -> int:
    """``view NAME.dti``: the animation viewer on a DTISession."""
    from ..animation.lights import LightError, lights_from_args
    from ..animation.session import DTISession
    from ..animation.storage import DTIFileError
    from ..viewer import AnimationViewer
    from . import UsageError

    given = [f"--{n}" for n in ("env", "width", "height", "fov", "up")
             if getattr(args, n) not in (None, [])]
    if given:
        raise UsageError(f"{args.prt}: {given[0]} is for PRT transfer; a NAME.dti is shown at "
                         f"its precomputed size and camera, lit by --light / --lights")
    try:
        lights = lights_from_args(args.light, args.lights)
    except LightError as exc:
        raise UsageError(str(exc)) from None
    rt = get_runtime(args.device)
    try:
        try:
            session = DTISession(rt, args.prt)
        except DTIFileError as exc:
            raise UsageError(str(exc)) from None
        _serve(AnimationViewer(session, lights), args,
               f"{Path(args.prt).name} ({len(session.frames)} frames at "
               f"{session.width}x{session.height}) on {rt.name}")
    finally:
        rt.close()
    return 0


def _serve(viewer, args, what: str) -> None:
    """Serve ``viewer`` on --host/--port until Ctrl-C, printing its address once listening."""
    from ..viewer import serve
    from . import UsageError

    def ready(site):
        host, port = site._server.sockets[0].getsockname()[:2]
        print(f"pyclrender view: {what}; open http://{host}:{port}/ (Ctrl-C to stop)",
              flush=True)
    try:
        serve(viewer, args.host, args.port, on_ready=ready)
    except OSError as exc:
        raise UsageError(f"cannot listen on {args.host}:{args.port}: {exc}") from None


def main(argv=None) -> int:
    from . import main as cli_main
    return cli_main(["view"] + list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
