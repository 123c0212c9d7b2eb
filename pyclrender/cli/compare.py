"""``pyclrender compare SCENE.xml``: our path tracer against Mitsuba 3 on the same scene.

Prints the mean relative difference, the 95th percentile of 8x8-block differences and the noise
ratio at equal samples per pixel (:mod:`pyclrender.benchmarks.mitsuba_compare`), and writes a
side-by-side PNG (ours | Mitsuba) and a difference image. Needs the ``[mitsuba]`` extra.
"""
from __future__ import annotations

import json
from pathlib import Path

from ..device import get_runtime


def register(sub, add_device_option) -> None:
    p = sub.add_parser("compare", help="render a Mitsuba XML scene with ours and with Mitsuba 3 "
                                       "and compare mean, blocks and noise")
    p.add_argument("scene", help="a Mitsuba 3 .xml scene file")
    p.add_argument("--spp", type=int, default=64, help="samples per pixel, each (default 64)")
    p.add_argument("--width", type=int, help="image width (default: the scene's)")
    p.add_argument("--height", type=int, help="image height (default: the scene's)")
    p.add_argument("-D", dest="define", action="append", default=[], metavar="NAME=VALUE",
                   help="a scene parameter ($NAME) for both renderers; repeatable")
    p.add_argument("--crop", type=int, nargs=4, metavar=("X0", "Y0", "X1", "Y1"),
                   help="figures over this pixel box only (half-open), e.g. glossy plates")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--exposure", type=float, default=0.0, help="PNG exposure in stops")
    p.add_argument("-o", "--output", default="compare",
                   help="stem of the PNGs: STEM-side-by-side.png, STEM-difference.png")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    add_device_option(p)
    p.set_defaults(run=run)


def run(args) -> int:
    from ..benchmarks.mitsuba_compare import compare_scene, mitsuba_status, write_figures
    from . import UsageError
    from .render import scene_parameters

    if not str(args.scene).lower().endswith(".xml") or not Path(args.scene).is_file():
        raise UsageError(f"{args.scene}: compare needs an existing Mitsuba .xml scene file")
    for name in ("spp", "width", "height"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise UsageError(f"--{name} must be >= 1, got {v}")
    ok, why = mitsuba_status()
    if not ok:
        raise UsageError(f"compare: {why}")
    params = scene_parameters(args.define, args.scene)
    rt = get_runtime(args.device)
    try:
        try:
            figures, ours, ref = compare_scene(rt, args.scene, params, args.spp, args.width,
                                               args.height, args.seed, args.crop)
        except ValueError as exc:
            raise UsageError(f"--crop: {exc}") from None
    finally:
        rt.close()
    side, diff = write_figures(args.output, ours, ref, args.exposure)
    figures.update({"side_by_side": str(side), "difference": str(diff), "scene": args.scene})
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    f = figures
    print(f"{args.scene}: {f['width']}x{f['height']}, {f['spp']} spp each, two seeds")
    print(f"  ours:    {f['ours']}, mean {f['mean_ours']:.5g}, {f['seconds_ours']:.2f} s "
          f"({f['samples_per_s_ours'] / 1e6:.3g} M samples/s)")
    print(f"  Mitsuba: {f['mitsuba']}, mean {f['mean_mitsuba']:.5g}, {f['seconds_mitsuba']:.2f} "
          f"s ({f['samples_per_s_mitsuba'] / 1e6:.3g} M samples/s)")
    print(f"  mean relative difference {100 * f['mean_rel_diff']:.2f} %, p95 8x8-block "
          f"difference {100 * f['p95_block']:.1f} %, noise ratio (ours / Mitsuba) "
          f"{f['noise_ratio']:.2f}")
    print(f"  wrote {side} and {diff}")
    return 0
