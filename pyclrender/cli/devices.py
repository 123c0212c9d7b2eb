"""``pyclrender devices``: every OpenCL platform and device, as a table or ``--json``."""
from __future__ import annotations

import json

from ..device import describe_all


def register(sub, add_device_option) -> None:
    p = sub.add_parser("devices", help="list OpenCL platforms and devices")
    p.add_argument("--json", action="store_true", help="print a JSON list of objects")
    p.set_defaults(run=run)


def _mib(n: int) -> str:
    return f"{n / 2 ** 20:,.0f} MiB" if n < 2 ** 34 else f"{n / 2 ** 30:,.1f} GiB"


def run(args) -> int:
    rows = describe_all()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    platform = None
    for r in rows:
        if r["platform"] != platform:
            platform = r["platform"]
            print(f"platform: {platform}")
        mark = "*" if r["default"] else " "
        print(f" {mark}[{r['index']}] {r['name']}  ({r['type']}, {r['version']})")
        print(f"      compute units {r['compute_units']}, global {_mib(r['global_mem_bytes'])}, "
              f"local {r['local_mem_bytes'] // 1024} KiB, max alloc {_mib(r['max_alloc_bytes'])}, "
              f"fp64 {'yes' if r['fp64'] else 'no'}")
    print("* = default device (choose another with --device INDEX|NAME or PYOPENCL_CTX)")
    return 0
