"""The ``pyclrender`` command: one sub-command a module, dispatched from here.

Exit codes: 0 success, 1 a failed check or an internal error, 2 bad input (a message names the
file, field or value; never a bare traceback for a user's mistake).
"""
from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from .. import __version__
from ..device import DeviceChoiceError, KernelBuildError, NoOpenCLError
from ..scene.errors import SceneError
from . import (animation, bench, compare, compress, devices, precompute, relight, render,
               selfcheck, view)

COMMANDS = (devices, selfcheck, render, compare, precompute, animation, compress, relight, view,
            bench)


class UsageError(ValueError):
    """A user's mistake found after argument parsing; printed and mapped to exit code 2."""


def add_device_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--device", "-d", metavar="D",
                   help="device index (see `pyclrender devices`) or a substring of its name; "
                        "default: $PYOPENCL_CTX, else a GPU, else PoCL")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pyclrender",
        description="OpenCL toolkit for realistic rendering that exploits light-transport coherence.")
    parser.add_argument("--version", action="version", version=f"pyclrender {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in COMMANDS:
        module.register(sub, add_device_option)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except (NoOpenCLError, DeviceChoiceError, UsageError, SceneError, FileNotFoundError) as exc:
        print(f"pyclrender: error: {exc}", file=sys.stderr)
        return 2
    except KernelBuildError as exc:
        print(f"pyclrender: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("pyclrender: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
