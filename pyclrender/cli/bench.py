"""``pyclrender bench WHAT``: benchmarks (medians of repeated runs on the chosen device)."""
from __future__ import annotations

import json

from ..device import get_runtime


def register(sub, add_device_option) -> None:
    p = sub.add_parser("bench", help="benchmarks: samples or rays per second, medians of runs")
    bsub = p.add_subparsers(dest="bench", metavar="WHAT")
    bsub.required = True
    k = bsub.add_parser("kernels", help="samples/s of the RNG, GGX sampling and SH evaluation")
    add_device_option(k)
    k.add_argument("-n", type=int, default=1 << 20, help="items per launch (default 2^20)")
    k.add_argument("--repeats", type=int, default=7, help="timed runs; the median is reported")
    k.add_argument("--json", action="store_true")
    k.set_defaults(run=run_kernels)


def run_kernels(args) -> int:
    from ..benchmarks.kernels import run_kernel_benches
    from . import UsageError
    if args.n < 1 or args.repeats < 1:
        raise UsageError(f"-n and --repeats must be >= 1 (got -n {args.n}, --repeats {args.repeats})")
    rt = get_runtime(args.device)
    try:
        n = min(args.n, 4096) if rt.oclgrind else args.n
        rows = run_kernel_benches(rt, n, args.repeats)
    finally:
        rt.close()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"bench kernels on {rows[0]['device']}: n = {n:,} per launch, median of {args.repeats}")
    print(f"  {'kernel':<34} {'median':>10} {'samples/s':>14}")
    for r in rows:
        print(f"  {r['kernel']:<34} {r['median_s'] * 1e3:>8.2f}ms {r['samples_per_s']:>14,.0f}")
    return 0
