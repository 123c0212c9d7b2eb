"""``pyclrender bench glossy SCENE``: MC, SHRC and SDRC for the glossy term at equal time.

Wired into ``pyclrender bench`` by :func:`add_parser`; the work is
:func:`pyclrender.benchmarks.glossy.bench_glossy`.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..device import get_runtime

SUMMARY_COLUMNS = ("method", "budget_s", "time_s", "relmse_glossy", "rmse_glossy",
                   "relmse_beauty", "rays", "seconds_per_ray", "effective_samples_per_path",
                   "records", "records_per_pixel", "hit_rate")


def add_parser(bsub, add_device_option) -> None:
    g = bsub.add_parser("glossy", help="glossy-term methods (MC, SHRC, SDRC) at equal time: "
                                       "error against a cached converged reference")
    g.add_argument("scene", help="a built-in scene (chess, gloss-ladder, ...) or a scene file")
    g.add_argument("--budgets", metavar="S,S,...",
                   help="seconds per method run (default 2,4,8,16; with --quick 1,2,4)")
    g.add_argument("--quick", action="store_true",
                   help="256 px wide, budgets 1,2,4 s, smaller reference: under two minutes")
    g.add_argument("--out", metavar="DIR", default="bench-glossy",
                   help="output folder (default ./bench-glossy)")
    g.add_argument("--methods", default="mc,shrc,sdrc",
                   help="comma-separated methods (default mc,shrc,sdrc; unregistered ones are "
                        "reported as skipped)")
    g.add_argument("--width", "--size", dest="size", type=int,
                   help="image width in pixels, the scene's aspect kept (default 512; 256 with "
                        "--quick): caching pays where records are shared by many pixels")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--cache", metavar="DIR",
                   help="reference cache folder (default $PYCLRENDER_CACHE_DIR or "
                        "~/.cache/pyclrender)/glossy-references")
    g.add_argument("--reference-rays", type=int, metavar="N",
                   help="rays per point of the glossy reference (default: 4x MC's effort at the "
                        "largest budget, a power of two, at least 512; 256 with --quick; its "
                        "own noise is subtracted from every error)")
    g.add_argument("--json", action="store_true", help="print the rows as JSON")
    g.add_argument("--quiet", action="store_true", help="no progress messages")
    add_device_option(g)
    g.set_defaults(run=run)


def parse_budgets(text):
    """``"1,2,4"`` -> [1.0, 2.0, 4.0]; None stays None (the mode's default)."""
    from . import UsageError
    if text is None:
        return None
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"--budgets {text!r}: expected comma-separated seconds, e.g. 1,2,4,8") \
            from None


def run(args) -> int:
    from ..benchmarks.csvout import format_table
    from ..benchmarks.glossy import check_budgets, split_methods, bench_glossy
    from ..core.rng import split_seed
    from ..scene import load_scene
    from . import UsageError

    budgets = parse_budgets(args.budgets)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    # everything a user can get wrong is checked before a device is opened
    for option, check in (("--budgets", lambda: budgets is None or check_budgets(budgets)),
                          ("--methods", lambda: split_methods(methods)),
                          ("--seed", lambda: split_seed(args.seed))):
        try:
            check()
        except ValueError as exc:
            raise UsageError(f"{option}: {exc}") from None
    if args.size is not None and not 4 <= args.size <= 2048:
        raise UsageError(f"--width must be in [4, 2048], got {args.size}")
    if args.reference_rays is not None and not 2 <= args.reference_rays <= 1 << 24:
        raise UsageError(f"--reference-rays must be in [2, 2**24], got {args.reference_rays}")
    load_scene(args.scene)  # a bad scene is a SceneError (exit 2) before the device starts
    rt = get_runtime(args.device)
    say = (lambda msg: None) if (args.quiet or args.json) else (
        lambda msg: print(msg, file=sys.stderr, flush=True))
    try:
        rows = bench_glossy(rt, args.scene, budgets, args.out, quick=args.quick,
                            methods=methods, width=args.size, seed=args.seed, progress=say,
                            cache_dir=args.cache, reference_rays=args.reference_rays)
    finally:
        rt.close()
    out = Path(args.out)
    summary = json.loads((out / "summary.json").read_text())
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    ref = summary["reference"]
    w, h = summary["resolution"]
    print(f"bench glossy {summary['scene']} {w}x{h} on {summary['device']}, seed {args.seed}: "
          f"reference {ref['rays_per_point']} rays per point "
          f"({'cached' if ref['computed_rays_per_point'] == 0 else 'computed'}), "
          f"{ref['spp']} spp; relMSE eps = {summary['epsilon']['rel']:g} mean(ref)^2, "
          f"reference noise floor {ref['noise_floor_relmse_glossy']:.3g} (subtracted from "
          f"every relMSE)")
    print(format_table(rows, SUMMARY_COLUMNS), end="")
    for r in summary["runs"]:
        params = ", ".join(f"{k}={v}" if not isinstance(v, (dict, list)) else
                           f"{k}=({len(v)} entries, see summary.json)"
                           for k, v in sorted(r["parameters"].items()))
        print(f"  {r['method']} at {r['budget_s']:g} s: effort {r['effort']:.4g} ({params})")
    for m, info in summary["methods"].items():
        print(f"  {m} secondary estimator: {info.get('secondary_estimator', '?')}")
    for r in summary["runs"]:
        by = r["parameters"].get("rays_by_purpose")
        if isinstance(by, dict):
            total = max(1, sum(by.values()))
            print(f"  {r['method']} at {r['budget_s']:g} s rays by purpose: " + ", ".join(
                f"{k} {v} ({100 * v / total:.0f}%)" for k, v in by.items()))
    top = max(summary["budgets_s"])
    methods = list(dict.fromkeys(r["method"] for r in rows))
    table = {}
    for r in summary["material_rows"]:
        if r["budget_s"] == top:
            param = f"n={r['exponent']:g}" if r["lobe"] == "phong" else f"alpha={r['alpha']:g}"
            table.setdefault(r["material"], {"material": r["material"], "lobe": r["lobe"],
                                             "parameter": param})[r["method"]] = r["relmse_glossy"]
    if table:
        print(f"relMSE of the glossy term per material at {top:g} s:")
        print(format_table(list(table.values()), ("material", "lobe", "parameter", *methods)),
              end="")
    for m, reason in summary["skipped"].items():
        print(f"  skipped {m}: {reason}")
    print(f"wrote {out}/glossy.csv, glossy_materials.csv, glossy.png, crops.png, summary.json "
          f"and one EXR per run")
    return 0
