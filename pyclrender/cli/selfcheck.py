"""``pyclrender selfcheck``: every kernel once on the chosen device against its reference."""
from __future__ import annotations

import json
import sys

from ..device import get_runtime
from ..selfcheck import run_checks


def register(sub, add_device_option) -> None:
    p = sub.add_parser("selfcheck", help="run every kernel once against its numpy reference")
    add_device_option(p)
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(run=run)


def run(args) -> int:
    rt = get_runtime(args.device)
    try:
        if not args.json:
            print(f"selfcheck on {rt.name} ({rt.device.platform.name.strip()})")
            print(f"  {'check':<50} {'result':<6} {'error':>10} {'tolerance':>10} {'time':>8}")

        def show(r):
            if not args.json:
                print(f"  {r.name:<50} {'pass' if r.ok else 'FAIL':<6} {r.error:>10.3g} "
                      f"{r.tolerance:>10.3g} {r.seconds:>7.2f}s", flush=True)
                if r.detail:
                    print(f"      {r.detail}", flush=True)

        results = run_checks(rt, progress=show)
        failed = [r for r in results if not r.ok]
        if args.json:
            print(json.dumps({"device": rt.name, "platform": rt.device.platform.name.strip(),
                              "checks": [r.__dict__ for r in results]}, indent=2))
        else:
            print(f"{len(results) - len(failed)} passed, {len(failed)} failed")
        return 1 if failed else 0
    finally:
        rt.close()
        sys.stdout.flush()
