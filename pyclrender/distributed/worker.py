"""What lives in a worker process: its OpenCL runtime, opened once, and per-job state kept between
tasks (a PRT runner with its BVH and built programs, LPCA data shards resident on the device).

Tasks that use the device hold :data:`DEVICE_LOCK`: a worker started with several threads
(``dask worker --nthreads 4``) still drives its one queue from one task at a time.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Callable, Optional

from distributed.diagnostics.plugin import WorkerPlugin

DEVICE_LOCK = threading.RLock()
_STATE = {"device": None, "need": True, "rt": None, "error": None}
_CACHE: "OrderedDict[tuple, object]" = OrderedDict()
CACHE_ENTRIES = 16      # a few jobs' worth: a long-lived worker serves job after job


def open_device(device, need_device: bool = True) -> None:
    """Open (once) the runtime for ``device``; an error is kept for :func:`device_status`."""
    from ..device import get_runtime

    with DEVICE_LOCK:
        if _STATE["rt"] is not None and device != _STATE["device"]:   # another job's choice
            _CACHE.clear()                  # runners and resident data belong to the old one
            _STATE["rt"].close()
            _STATE["rt"] = None
        _STATE.update(device=device, need=need_device)
        if _STATE["rt"] is not None or not need_device:
            _STATE["error"] = None
            return
        try:
            _STATE["rt"] = get_runtime(device)
            _STATE["error"] = None
        except Exception as exc:  # noqa: BLE001 - reported to the driver, which exits 2
            _STATE["error"] = f"{type(exc).__name__}: {exc}"


def device_status() -> tuple:
    """(device name or None, error text or None) of this worker."""
    rt = _STATE["rt"]
    return (rt.name if rt is not None else None), _STATE["error"]


def runtime():
    """This worker's runtime, opened on first use with the plugin's device choice."""
    if _STATE["rt"] is None:
        open_device(_STATE["device"], True)
        if _STATE["rt"] is None:
            raise RuntimeError(f"this worker has no OpenCL device: {_STATE['error']}")
    return _STATE["rt"]


def cached(key: tuple, make: Callable[[], object]):
    """The object for ``key`` made once in this process (least recently used dropped first)."""
    with DEVICE_LOCK:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            return _CACHE[key]
        value = make()
        _CACHE[key] = value
        while len(_CACHE) > CACHE_ENTRIES:
            _CACHE.popitem(last=False)
        return value


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3       # glibc's mallopt parameters (malloc.h)


def tune_malloc(mmap_threshold: int = 32 << 20, trim_threshold: int = 64 << 20) -> bool:
    """Undo Dask's ``MALLOC_TRIM_THRESHOLD_=65536`` for this process (glibc only).

    Dask's nanny sets it so that workers hand freed memory back to the system; setting it also
    turns off glibc's adaptive mmap threshold, so every temporary above 128 kB (the per-cluster
    products of the LPCA update, the launch buffers of a PRT block) becomes an mmap, page faults
    and an munmap: measured on the horse's order-4 transfer, the LPCA update took twice the CPU
    time in a worker as in a plain process. These values are where glibc's adaptive thresholds
    settle on 64-bit (mmap threshold at most 32 MiB, trim twice that). Returns whether applied.
    """
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
        if libc is None or not hasattr(libc, "mallopt"):
            return False
        return bool(libc.mallopt(M_MMAP_THRESHOLD, mmap_threshold)) and \
            bool(libc.mallopt(M_TRIM_THRESHOLD, trim_threshold))
    except OSError:
        return False


class DevicePlugin(WorkerPlugin):
    """Opens the worker's device when it starts (and again in a worker restarted by its nanny)."""

    def __init__(self, device: Optional[str] = None, need_device: bool = True):
        self.device, self.need_device = device, need_device

    def setup(self, worker) -> None:
        tune_malloc()
        open_device(self.device, self.need_device)
