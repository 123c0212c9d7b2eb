"""The BLAS under numpy: what it is (for benchmark reports) and a one-thread scope for loops of
small products.

A loop over clusters issues thousands of products of a few hundred rows; a multi-threaded BLAS
spends more on waking and spinning its threads than on the work there, and far more when other
processes share the cores (measured on the horse: one round of per-cluster PCA 13 s with 2 OpenBLAS
threads under load, 1.8 s with one). Large products (brute-force classification) keep all threads.
"""
from __future__ import annotations

import os
from contextlib import contextmanager

from threadpoolctl import threadpool_info, threadpool_limits

_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")


@contextmanager
def single_thread():
    """BLAS limited to one thread inside the block."""
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def blas_info() -> dict:
    """The first BLAS numpy loaded: library, version, threads, core type, and the OpenBLAS
    environment variables as set (None when unset)."""
    import numpy  # noqa: F401  (loads the BLAS)
    pools = [p for p in threadpool_info() if p.get("user_api") == "blas"]
    p = pools[0] if pools else {}
    return {"blas": p.get("internal_api"), "version": p.get("version"),
            "threads": p.get("num_threads"), "architecture": p.get("architecture"),
            "env": {k: os.environ.get(k) for k in _ENV}}
