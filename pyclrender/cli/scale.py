"""``--workers N`` / ``--scheduler ADDRESS`` of the commands that scale out on Dask (precompute,
compress): the options, the cluster they ask for, and their errors as exit code 2."""
from __future__ import annotations

import argparse
import sys
from contextlib import contextmanager
from typing import Iterator, Optional


def add_scale_options(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, metavar="N",
                   help="run on a local Dask cluster of N worker processes, each with its share "
                        "of the cores (needs the dask extra: pip install \"pyclrender[dask]\")")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the workers of a running Dask scheduler (tcp://HOST:8786); "
                        "each worker opens --device (or its own PYOPENCL_CTX)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="SECONDS",
                   help="with --workers/--scheduler: seconds to reach the scheduler and see a "
                        "worker before giving up (default 10)")


def wants_cluster(args) -> bool:
    return args.workers is not None or args.scheduler is not None


class TaskLine:
    """Dask progress (tasks done, rate) as text for a progress line."""

    def __init__(self):
        self.text = ""

    def __call__(self, done: int, total: int, rate: float) -> None:
        self.text = f"| dask {done}/{total} tasks {rate:.1f}/s"


@contextmanager
def cluster_from_args(args, need_device: bool = True) -> Iterator[Optional[object]]:
    """The :class:`pyclrender.distributed.cluster.Cluster` the options ask for (None without
    them); every :class:`~pyclrender.distributed.DistributedError` becomes a UsageError."""
    from . import UsageError

    if not wants_cluster(args):
        yield None
        return
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected an integer >= 1")
    try:
        from ..distributed import DistributedError, connect
    except ImportError as exc:      # pragma: no cover - the package itself needs nothing
        raise UsageError(str(exc)) from None
    try:
        with connect(args.workers, args.scheduler, device=args.device, need_device=need_device,
                     timeout=args.connect_timeout, log=lambda s: print(s, file=sys.stderr, flush=True)) as cluster:
            yield cluster
    except DistributedError as exc:
        raise UsageError(str(exc)) from None
