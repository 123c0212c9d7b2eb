"""Scale-out on Dask's ``distributed`` scheduler: the PRT precompute in blocks of vertices and the
LPCA iterations as map (classify shards) and per-cluster update, on a ``LocalCluster`` of worker
processes or an existing cluster. Results are bit-identical to the single-process run: every task
is a pure function of its inputs and the driver assembles results in a fixed order.

Needs the ``dask`` extra (``pip install "pyclrender[dask]"``); nothing else imports this package.
"""
from .cluster import DASK_HINT, Cluster, DistributedError, attach, connect, dask_available

__all__ = ["DASK_HINT", "Cluster", "DistributedError", "attach", "connect", "dask_available"]
