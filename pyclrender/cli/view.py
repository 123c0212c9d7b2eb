"""``pyclrender view NAME.prt|NAME.cpca [--env MAP ...]``: relight in the browser.

A local web server (bound to 127.0.0.1 unless ``--host`` says otherwise) serving one page whose
controls (environment among those named here, rotation, exposure, orbit by dragging, zoom by the
wheel) drive a relighting session on the OpenCL device; frames stream to the page as they are made.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..device import get_runtime


def register(sub, add_device_option) -> None:
    p = sub.add_parser("view", help="relight a NAME.prt or NAME.cpca live in the browser")
    p.add_argument("prt", help="a NAME.prt (pyclrender precompute) or NAME.cpca (pyclrender "
                               "compress) folder")
    p.add_argument("--env", action="append", default=[], metavar="MAP",
                   help="environment map (.hdr, .exr) or constant:R,G,B; repeat to offer "
                        "several (default: constant:1,1,1)")
    p.add_argument("--port", type=int, default=8080, help="TCP port (default 8080; 0: any free)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=360)
    p.add_argument("--fov", type=float, default=40.0, help="vertical field of view, degrees")
    p.add_argument("--up", default="0,1,0", help="the mesh's up axis: the camera's up and the "
                                                 "orbit's pole (default 0,1,0; the shared horse "
                                                 "stands along 0,0,1)")
    add_device_option(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from ..prt.compressed import CompressedFileError
    from ..prt.lighting import parse_environment
    from ..prt.storage import TransferFileError
    from ..relight.orbit import framing_camera
    from ..relight.session import RelightSession, load_data
    from ..scene.errors import SceneError
    from ..viewer import Viewer, serve
    from . import UsageError

    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be in 0..65535, got {args.port}")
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
        viewer = Viewer(session, envs)

        def ready(site):
            host, port = site._server.sockets[0].getsockname()[:2]
            print(f"pyclrender view: {Path(args.prt).name} on {rt.name}; open "
                  f"http://{host}:{port}/ (Ctrl-C to stop)", flush=True)
        try:
            serve(viewer, args.host, args.port, on_ready=ready)
        except OSError as exc:
            raise UsageError(f"cannot listen on {args.host}:{args.port}: {exc}") from None
    finally:
        rt.close()
    return 0


def main(argv=None) -> int:
    from . import main as cli_main
    return cli_main(["view"] + list(sys.argv[1:] if argv is None else argv))


if __name__ == "__main__":
    sys.exit(main())
