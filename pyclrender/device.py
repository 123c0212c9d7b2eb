"""OpenCL platforms and devices: enumeration, choice, and the one place programs are built.

Choosing a device: an explicit ``--device`` (a flat index as listed by ``pyclrender devices``, or a
case-insensitive substring of the device or platform name), else ``PYOPENCL_CTX`` (PyOpenCL's own
``"platform:device"`` convention), else a GPU if one is present, else PoCL, else any CPU. Oclgrind,
the simulator, is never chosen unless asked for: it is orders of magnitude slower.

Programs are built from ``kernels/`` with ``-I`` to that folder, and PyOpenCL's on-disk binary cache
(keyed by source, the headers it includes, options and device) does the caching; built programs and
kernel objects are also memoised per :class:`Runtime` so callers never retrieve a kernel twice.
"""
from __future__ import annotations

import os
import tempfile
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Iterable, Optional, Sequence

import numpy as np
import pyopencl as cl

POCL_FIX = 'pip install "pyclrender[pocl]"'


class NoOpenCLError(RuntimeError):
    """No OpenCL platform is installed, or no device matches the request."""


class DeviceChoiceError(ValueError):
    """``--device`` or ``PYOPENCL_CTX`` names no device present."""


class KernelBuildError(RuntimeError):
    """An OpenCL program failed to build; the message holds the file and the build log."""


@lru_cache(maxsize=1)
def kernel_dir() -> Path:
    """The folder of OpenCL sources: inside the installed package, else the source tree's."""
    try:
        path = Path(str(resources.files("pyclrender.kernels")))
        if (path / "philox.h").is_file():
            return path
    except ModuleNotFoundError:
        pass
    path = Path(__file__).resolve().parent.parent / "kernels"
    if (path / "philox.h").is_file():
        return path
    raise FileNotFoundError("pyclrender's kernels/ folder is missing from the installation")


def platforms() -> list:
    try:
        found = cl.get_platforms()
    except cl.Error:
        found = []
    if not found:
        raise NoOpenCLError(
            "No OpenCL platform found. Install the PoCL CPU device with: " + POCL_FIX)
    return found


def all_devices() -> list:
    """Every device of every platform, in the flat order ``pyclrender devices`` numbers them."""
    return [d for p in platforms() for d in p.get_devices()]


def is_oclgrind(device) -> bool:
    return "oclgrind" in device.platform.name.lower()


def is_pocl(device) -> bool:
    return "portable computing language" in device.platform.name.lower() or \
        "pocl" in device.platform.name.lower()


def device_type_name(device) -> str:
    if is_oclgrind(device):
        return "SIMULATOR"
    t = device.type
    for flag, name in ((cl.device_type.GPU, "GPU"), (cl.device_type.ACCELERATOR, "ACCELERATOR"),
                       (cl.device_type.CPU, "CPU")):
        if t & flag:
            return name
    return "OTHER"


def describe(device, index: Optional[int] = None) -> dict:
    """The facts ``pyclrender devices`` prints, as a JSON-ready dict."""
    extensions = device.extensions.split()
    info = {
        "index": index,
        "platform": device.platform.name.strip(),
        "name": device.name.strip(),
        "type": device_type_name(device),
        "compute_units": int(device.max_compute_units),
        "global_mem_bytes": int(device.global_mem_size),
        "local_mem_bytes": int(device.local_mem_size),
        "max_alloc_bytes": int(device.max_mem_alloc_size),
        "max_work_group_size": int(device.max_work_group_size),
        "fp64": "cl_khr_fp64" in extensions or bool(getattr(device, "double_fp_config", 0)),
        "version": device.version.strip(),
    }
    return info


def describe_all() -> list:
    """:func:`describe` of every device in ``--device`` index order, each with ``default`` (the one
    chosen when no device is named; none when only Oclgrind is present or PYOPENCL_CTX names
    nothing)."""
    devices = all_devices()
    rows = [describe(d, i) for i, d in enumerate(devices)]
    try:
        default = choose_device(None)
        default_index = next(i for i, d in enumerate(devices) if d == default)
    except (DeviceChoiceError, NoOpenCLError, StopIteration):
        default_index = None
    for r in rows:
        r["default"] = r["index"] == default_index
    return rows


def labels(d) -> str:
    """What a name substring is matched against: device and platform names, 'pocl', the type."""
    words = [d.name, d.platform.name]
    if isinstance(d, _PlatformView):
        return " ".join(words).lower()
    if is_pocl(d):
        words.append("pocl")
    words.append(device_type_name(d))
    return " ".join(words).lower()


def _match(devices: Sequence, spec: str, source: str):
    spec = spec.strip()
    if spec.isdigit():
        i = int(spec)
        if i < len(devices):
            return devices[i]
        raise DeviceChoiceError(
            f"{source}={spec!r}: there are only {len(devices)} devices (0..{len(devices) - 1}); "
            "see `pyclrender devices`")
    low = spec.lower()
    hits = [d for d in devices if low in labels(d)]
    if hits:
        return hits[0]
    names = ", ".join(f"{i}: {d.name.strip()} ({d.platform.name.strip()})"
                      for i, d in enumerate(devices))
    raise DeviceChoiceError(f"{source}={spec!r} matches no device; present: {names}")


def _from_pyopencl_ctx(value: str):
    """PyOpenCL's convention: ``"P"`` or ``"P:D"``, each an index or a name substring."""
    plats = platforms()
    parts = value.split(":")
    plat = _match([_PlatformView(p) for p in plats], parts[0], "PYOPENCL_CTX").p
    devs = plat.get_devices()
    if len(parts) > 1 and parts[1] != "":
        return _match(devs, parts[1], "PYOPENCL_CTX")
    return devs[0]


class _PlatformView:
    """Lets platforms be matched by the same index-or-substring rule as devices."""

    def __init__(self, p):
        self.p = p
        self.name = p.name
        self.platform = p


def choose_device(spec: Optional[str] = None):
    """The device for ``--device SPEC``; see the module docstring for the order of choice."""
    devices = all_devices()
    if spec not in (None, ""):
        return _match(devices, str(spec), "--device")
    env = os.environ.get("PYOPENCL_CTX")
    if env:
        return _from_pyopencl_ctx(env)
    usable = [d for d in devices if not is_oclgrind(d)]
    for pick in ([d for d in usable if d.type & cl.device_type.GPU],
                 [d for d in usable if is_pocl(d)],
                 [d for d in usable if d.type & cl.device_type.CPU],
                 usable):
        if pick:
            return pick[0]
    raise NoOpenCLError(
        "Only the Oclgrind simulator is present; pass --device oclgrind to use it, "
        "or install the PoCL CPU device with: " + POCL_FIX)


class Runtime:
    """A context and queue on one device, with memoised programs and kernels.

    On Oclgrind the context is created with its checks for data races and uninitialised values on,
    and its diagnostics sent to a log file of this runtime's; :meth:`oclgrind_report` returns what
    was logged since the last call, so a caller can fail on any report.
    """

    def __init__(self, device):
        self.device = device
        self.oclgrind = is_oclgrind(device)
        self._log_path: Optional[str] = None
        self._log_pos = 0
        if self.oclgrind:
            fd, self._log_path = tempfile.mkstemp(prefix="pyclrender-oclgrind-", suffix=".log")
            os.close(fd)
            saved = {k: os.environ.get(k) for k in _OCLGRIND_ENV}
            os.environ.update({"OCLGRIND_LOG": self._log_path, "OCLGRIND_DATA_RACES": "1",
                               "OCLGRIND_UNINITIALIZED": "1"})
            try:
                self.ctx = cl.Context([device])
            finally:
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
        else:
            self.ctx = cl.Context([device])
        self.queue = cl.CommandQueue(self.ctx)
        self._programs: dict = {}
        self._kernels: dict = {}

    @property
    def name(self) -> str:
        return self.device.name.strip()

    def program(self, filename: str, defines: Iterable[str] = ()):
        key = (filename, tuple(defines))
        prg = self._programs.get(key)
        if prg is None:
            prg = build_program(self.ctx, self.device, filename, key[1])
            self._programs[key] = prg
        return prg

    def kernel(self, filename: str, name: str, defines: Iterable[str] = ()):
        key = (filename, name, tuple(defines))
        knl = self._kernels.get(key)
        if knl is None:
            knl = getattr(self.program(filename, key[2]), name)
            self._kernels[key] = knl
        return knl

    def scratch(self, nbytes: int) -> "cl.Buffer":
        """A read-write device buffer that kernels write before other kernels read it. On
        Oclgrind it is initialised from the host: there (measured) a buffer that reuses a
        released, smaller buffer's id has its kernel writes past the old size counted as
        uninitialised when a later kernel reads them, so the report depends on which buffers
        earlier code released; and enqueue_fill_buffer's memory counts as uninitialised even after
        a kernel has written it. Elsewhere it is a plain allocation."""
        mf = cl.mem_flags
        if not self.oclgrind:
            return cl.Buffer(self.ctx, mf.READ_WRITE, max(1, int(nbytes)))
        return cl.Buffer(self.ctx, mf.READ_WRITE | mf.COPY_HOST_PTR,
                         hostbuf=np.zeros(max(1, int(nbytes)), np.uint8))

    def oclgrind_report(self) -> str:
        """Oclgrind diagnostics logged since the previous call ('' when none, or not Oclgrind)."""
        if not self._log_path:
            return ""
        self.queue.finish()
        with open(self._log_path, "r", errors="replace") as f:
            f.seek(self._log_pos)
            text = f.read()
            self._log_pos = f.tell()
        return text.strip()

    def __deepcopy__(self, memo) -> "Runtime":
        # a handle on a device and its built programs: copies share it (scikit-learn's clone
        # deep-copies an estimator's parameters, LPCA(device=rt) among them)
        return self

    def __enter__(self) -> "Runtime":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._log_path and os.path.exists(self._log_path):
            os.unlink(self._log_path)
            self._log_path = None


_OCLGRIND_ENV = ("OCLGRIND_LOG", "OCLGRIND_DATA_RACES", "OCLGRIND_UNINITIALIZED")


def build_options(device, defines: Iterable[str] = ()) -> list:
    opts = ["-I", str(kernel_dir())] + [f"-D{d}" for d in defines]
    if is_oclgrind(device):
        # Oclgrind's uninitialised-value checker aborts on LLVM's `freeze` instruction, which the
        # optimiser emits (for a fused div/rem, say); unoptimised code has none and keeps line info.
        opts.append("-cl-opt-disable")
    return opts


def build_source(ctx, device, source: str, label: str, defines: Iterable[str] = ()):
    """Build OpenCL C source for one device; on failure raise with the label and build log."""
    options = build_options(device, defines)
    try:
        return cl.Program(ctx, source).build(options=options, devices=[device])
    except cl.Error as exc:
        raise KernelBuildError(
            f"OpenCL build of {label} failed on {device.name.strip()} "
            f"({device.platform.name.strip()}), options {options}:\n{exc}") from None


def build_program(ctx, device, filename: str, defines: Iterable[str] = ()):
    """Build ``kernels/filename`` through an ``#include``, so that every compiler's build log names
    the file and its lines (Oclgrind ignores ``#line``) and PyOpenCL's cache hashes its contents."""
    if not (kernel_dir() / filename).is_file():
        raise FileNotFoundError(f"no kernel source kernels/{filename} in {kernel_dir()}")
    source = f'#include "{filename}"\n'

    return build_source(ctx, device, source, f"kernels/{filename}", defines)


def get_runtime(spec: Optional[str] = None) -> Runtime:
    return Runtime(choose_device(spec))
