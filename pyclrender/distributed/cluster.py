"""Joining a Dask cluster: a ``LocalCluster`` of N worker processes, or an existing scheduler.

Each worker opens its OpenCL device once (:class:`.worker.DevicePlugin`, also on a worker that
restarts after a crash) and keeps it, its built programs and its per-job state for the tasks it
runs. A local worker's PoCL is limited to its share of the cores (PoCL 3 reads
``POCL_MAX_PTHREAD_COUNT``, PoCL 5 and later ``POCL_CPU_MAX_CU_COUNT``; both are set), and its BLAS
to one thread, so N workers use the cores one process alone would.

Everything that can go wrong before the first task (no Dask, a scheduler that does not answer, no
worker, a worker without the device) raises :class:`DistributedError` within ``timeout`` seconds.
"""
from __future__ import annotations

import logging
import os
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable, Iterator, Optional

DASK_HINT = 'pip install "pyclrender[dask]"'
CONNECT_TIMEOUT = 10.0          # seconds to reach a scheduler and see a worker


class DistributedError(ValueError):
    """No Dask installed, a scheduler that cannot be reached, or workers that cannot run tasks."""


def dask_available() -> bool:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def require_dask(what: str = "--workers/--scheduler") -> None:
    if not dask_available():
        raise DistributedError(f"{what} needs Dask's distributed scheduler, an optional extra: "
                               f"{DASK_HINT}")


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:          # not Linux
        return os.cpu_count() or 1


def worker_env(n_workers: int, cores_per_worker: Optional[int] = None) -> dict:
    """Environment of a local worker: its share of the cores for PoCL (or ``cores_per_worker``),
    one BLAS thread."""
    share = str(cores_per_worker or max(1, cores() // n_workers))
    return {"POCL_MAX_PTHREAD_COUNT": share, "POCL_CPU_MAX_CU_COUNT": share,
            "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass
class Cluster:
    """A connected client and what the tasks need to know about its workers."""

    client: object
    n_workers: int
    device_name: str
    dashboard: Optional[str]
    local: bool


def _check_workers(client, device, need_device: bool, timeout: float) -> tuple:
    """Register the device plugin, wait for a worker, and return (n_workers, device names)."""
    from .worker import DevicePlugin, device_status

    try:
        client.wait_for_workers(1, timeout=timeout)
    except (TimeoutError, OSError) as exc:
        raise DistributedError(f"the scheduler at {client.scheduler.address} has no worker "
                               f"(none joined in {timeout:g} s: {exc}); start some with "
                               "`dask worker ADDRESS`") from None
    client.register_plugin(DevicePlugin(device, need_device), name="pyclrender-device")
    status = client.run(device_status)
    bad = {addr: err for addr, (name, err) in status.items() if err}
    if bad:
        addr, err = sorted(bad.items())[0]
        raise DistributedError(f"worker {addr} cannot open its OpenCL device "
                               f"(--device {device or 'default'}): {err}"
                               + (f" ({len(bad)} of {len(status)} workers)" if len(bad) > 1
                                  else ""))
    names = sorted({name for name, _ in status.values() if name})
    return len(status), ", ".join(names) if names else "numpy"


def attach(client, device=None, need_device: bool = True, timeout: float = CONNECT_TIMEOUT,
           log: Callable[[str], None] = lambda s: None, local: bool = False) -> Cluster:
    """A :class:`Cluster` for a ``distributed.Client`` the caller made and keeps (the Python
    API's ``client=``): its workers get the device plugin and are checked as :func:`connect`
    does."""
    require_dask()
    from distributed import Client

    if not isinstance(client, Client):
        raise DistributedError(f"client={client!r}: expected a distributed.Client")
    n, names = _check_workers(client, device, need_device, timeout)
    link = getattr(client, "dashboard_link", None) if \
        "dashboard" in client.scheduler_info().get("services", {}) else None
    log(f"dask: {n} worker{'s' if n != 1 else ''} on {names}"
        + (f"; dashboard {link}" if link else ""))
    return Cluster(client, n, names, link, local)


@contextmanager
def connect(workers: Optional[int] = None, scheduler: Optional[str] = None, device=None,
            need_device: bool = True, timeout: float = CONNECT_TIMEOUT,
            log: Callable[[str], None] = lambda s: None,
            cores_per_worker: Optional[int] = None) -> Iterator[Cluster]:
    """A :class:`Cluster` for ``workers`` local processes or the scheduler at ``scheduler``.

    Parameters
    ----------
    workers : int, optional
        Start a ``LocalCluster`` of this many single-threaded worker processes.
    scheduler : str, optional
        Address of a running scheduler (``tcp://HOST:8786``); its workers are used as they are.
    device : str, optional
        The device every worker opens (as ``--device``; None: the worker's own ``PYOPENCL_CTX``,
        else a GPU, else PoCL).
    need_device : bool
        False for work without OpenCL (brute-force LPCA): a worker without a device is fine.
    cores_per_worker : int, optional
        PoCL threads of a local worker (default: the cores divided among the workers).
    """
    require_dask()
    if (workers is None) == (scheduler is None):
        raise DistributedError("give either a number of workers or a scheduler address")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise DistributedError(f"--workers {workers!r}: expected an integer >= 1")
    from distributed import Client, LocalCluster

    cluster = client = None
    try:
        if workers is not None:
            try:
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", env=worker_env(workers, cores_per_worker),
                                       silence_logs=logging.ERROR)
            except Exception as exc:      # noqa: BLE001 - Nanny failures come as many types
                raise DistributedError(f"cannot start {workers} local Dask workers: "
                                       f"{type(exc).__name__}: {exc}") from None
            client = Client(cluster, timeout=timeout)
        else:
            try:
                client = Client(scheduler, timeout=timeout)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise DistributedError(f"--scheduler {scheduler}: cannot reach a Dask scheduler "
                                       f"({type(exc).__name__}: {exc})") from None
        yield attach(client, device, need_device, timeout, log, local=cluster is not None)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
