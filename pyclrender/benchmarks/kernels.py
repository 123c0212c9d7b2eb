"""``pyclrender bench kernels``: samples per second of the core kernels on one device.

Each entry prepares device-resident buffers once and times the kernel launch to completion, so the
figure is the kernel's, not the host transfers'.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import pyopencl as cl

from ..device import Runtime
from ..core.rng import split_seed
from .timing import median_seconds


def bench_rng(rt: Runtime, n: int) -> Callable[[], None]:
    """n uniforms: n/4 streams of one sample, 4 dimensions (one Philox call each)."""
    n_ids = max(1, n // 4)
    out = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, n_ids * 4 * 4)
    knl = rt.kernel("rng.cl", "rng_uniform")
    lo, hi = split_seed(1)
    args = (np.uint32(lo), np.uint32(hi), np.uint32(0), np.uint32(n_ids), np.uint32(1),
            np.uint32(4), out)

    def launch():
        knl(rt.queue, (n_ids,), None, *args)
        rt.queue.finish()
    return launch


def kernel_benches() -> dict:
    """name -> (factory(rt, n) -> launch, samples per item). Imported lazily: each module owns its."""
    from ..core.sampling import bench_sampling
    from ..core.sh import bench_sh
    return {
        "rng (philox4x32-10 uniforms)": bench_rng,
        "sampling (GGX visible normals)": bench_sampling,
        "sh (l <= 8, 81 coefficients)": bench_sh,
    }


def run_kernel_benches(rt: Runtime, n: int, repeats: int) -> list:
    rows = []
    for name, factory in kernel_benches().items():
        launch = factory(rt, n)
        med, lo, hi = median_seconds(launch, repeats)
        rows.append({"kernel": name, "device": rt.name, "n": n, "repeats": repeats,
                     "median_s": med, "min_s": lo, "max_s": hi, "samples_per_s": n / med})
    return rows
