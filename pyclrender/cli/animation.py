"""``pyclrender precompute-animation SCENE -o NAME.dti`` and ``pyclrender relight NAME.dti``.

The precompute is the adaptive direct-to-indirect transfer of :mod:`pyclrender.animation`
(explore, LPCA subspaces, reconstruct); one quality parameter, ``--explore F`` (the fraction of
view samples explored in full) or ``--target-error E`` (the held-out check that sends a row to
full exploration), sets the rest, and the chosen values are in ``NAME.dti/meta.json``. An
interrupted precompute resumes when run again with the same arguments.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from .scale import TaskLine, add_scale_options, cluster_from_args


def register(sub, add_device_option) -> None:
    p = sub.add_parser("precompute-animation",
                       help="precompute the direct-to-indirect transfer of an animated scene "
                            "into NAME.dti (resumable)")
    p.add_argument("scene", help="an animated built-in scene (cornell-animated, turntable) or "
                                 ".toml file")
    p.add_argument("--frames", metavar="A:B", help="frames A to B inclusive (A:B:STEP for every "
                                                   "STEP-th; default: all)")
    p.add_argument("--gathers", type=int, default=1024, help="gather samples (default 1024)")
    p.add_argument("--width", type=int, default=160, help="view samples across (default 160)")
    p.add_argument("--height", type=int, default=90, help="view samples down (default 90)")
    q = p.add_mutually_exclusive_group()
    q.add_argument("--explore", type=float, metavar="F",
                   help="fraction of view samples explored in full (default 0.02)")
    q.add_argument("--target-error", type=float, metavar="E",
                   help="held-out G-weighted rms visibility error above which a row is "
                        "explored in full (default 0.3; lower: more rows computed in full)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--keep-rows", action="store_true",
                   help="also store the reconstructed rows (small runs: dense relighting)")
    p.add_argument("-o", "--output", required=True, help="NAME.dti folder to write")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_device_option(p)
    add_scale_options(p)
    p.set_defaults(run=run_precompute)


def parse_frames(text, frames, what: str = "--frames") -> list:
    """``A:B`` (inclusive) or ``A:B:STEP`` or ``T`` within the scene's ``frames`` range."""
    from . import UsageError

    if text is None:
        return list(frames)
    parts = text.split(":")
    try:
        nums = [int(x) for x in parts]
    except ValueError:
        raise UsageError(f"{what} {text!r}: expected A:B, A:B:STEP or T (integers)") from None
    if len(nums) == 1:
        nums = [nums[0], nums[0]]
    if len(nums) not in (2, 3) or (len(nums) == 3 and nums[2] < 1) or nums[1] < nums[0]:
        raise UsageError(f"{what} {text!r}: expected A:B with A <= B (and STEP >= 1)")
    out = list(range(nums[0], nums[1] + 1, nums[2] if len(nums) == 3 else 1))
    bad = [t for t in out if t not in frames]
    if bad:
        raise UsageError(f"{what} {text!r}: frame {bad[0]} is outside {frames[0]}..{frames[-1]}")
    return out


def run_precompute(args) -> int:
    from ..animation.precompute import Settings, precompute_animation
    from ..animation.storage import DTIFileError
    from ..device import get_runtime
    from ..scene import load_scene
    from . import UsageError
    from .progress import Progress

    out = Path(args.output)
    if out.suffix != ".dti":
        raise UsageError(f"-o {args.output}: the output is a NAME.dti folder")
    for name in ("gathers", "width", "height"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.gathers < 16:
        raise UsageError(f"--gathers must be >= 16, got {args.gathers}")
    if args.explore is not None and not 0 < args.explore <= 1:
        raise UsageError(f"--explore must be in (0, 1], got {args.explore}")
    if args.target_error is not None and not (math.isfinite(args.target_error)
                                              and args.target_error > 0):
        raise UsageError(f"--target-error must be > 0, got {args.target_error}")
    scene = load_scene(args.scene)
    if scene.animation is None:
        raise UsageError(f"{args.scene}: the scene is not animated (it has no [animation] "
                         f"table); animation relighting needs keyframes")
    frames = parse_frames(args.frames, list(scene.animation.frames))
    source = args.scene if Path(args.scene).suffix.lower() != ".toml" else \
        str(Path(args.scene).resolve())
    settings = Settings(frames, args.width, args.height, args.gathers, seed=args.seed,
                        keep_rows=args.keep_rows)
    if args.explore is not None:
        settings.explore = args.explore
    if args.target_error is not None:
        settings.target_error = args.target_error
    bars = {}
    tasks = TaskLine()

    def progress(stage, frac):
        if args.quiet or args.json:
            return
        if stage not in bars:
            bars[stage] = Progress(f"{stage:>20}", 100, "%")
        bars[stage].update(round(100 * frac, 1), tasks.text if stage == "explore" else "")

    # with --workers/--scheduler the explored full rows (the heavy stage) run on the workers in
    # blocks of frames x rows; the driver keeps the samples, subspaces and reconstruction
    with cluster_from_args(args) as cluster:
        executor = None
        if cluster is not None:
            from ..distributed.dti import DaskTensorExecutor
            executor = DaskTensorExecutor(cluster, tasks)
        rt = get_runtime(args.device)
        try:
            store = precompute_animation(rt, scene, out, settings, progress, source=source,
                                         executor=executor)
        except DTIFileError as exc:
            raise UsageError(str(exc)) from None
        except ValueError as exc:
            raise UsageError(f"precompute-animation: {exc}") from None
        finally:
            rt.close()
    summary = {**store.meta["summary"], "derived": store.meta["derived"],
               "seconds_by_stage": store.meta["stats"]["seconds"], "output": str(out)}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        s = summary
        print(f"{scene.name}: {s['frames']} frames at {s['width']}x{s['height']}, "
              f"{s['gathers']} gathers -> {out}")
        print(f"  explored {100 * s['explored_fraction']:.1f}% of view samples, traced "
              f"{100 * s['computed_fraction']:.2f}% of the tensor's entries ({s['rays']:,} rays, "
              f"{100 * s['rays_over_dense']:.1f}% of dense), {100 * s['fallback_fraction']:.1f}% "
              f"of reconstructed rows sent to full exploration")
        print(f"  run time: {s['clusters']} clusters x {s['components']} components, "
              f"{s['storage_mb']:.1f} MB; {s['precompute_s']:.1f} s ("
              + ", ".join(f"{k} {v:.1f}" for k, v in s["seconds_by_stage"].items()) + ")")
    return 0


def run_relight(args) -> int:
    """``relight NAME.dti --light ... [--lights FILE] [--frames A:B] -o DIR``."""
    import time

    from ..animation.lights import LightError, lights_from_args
    from ..animation.session import DTISession
    from ..animation.storage import DTIFileError
    from ..device import get_runtime
    from ..imageio import write_exr, write_png
    from . import UsageError

    if args.env is not None:
        raise UsageError(f"{args.prt}: --env is for .prt/.cpca transfer; a NAME.dti is relit "
                         f"by --light KIND:key=value... or --lights FILE.toml")
    try:
        lights = lights_from_args(args.light, args.lights)
    except LightError as exc:
        raise UsageError(str(exc)) from None
    if not lights:
        raise UsageError(f"{args.prt}: give at least one --light (e.g. point:pos=0,0.8,0:"
                         f"color=2,2,2) or --lights FILE.toml")
    out = Path(args.output or "relit")
    if out.suffix.lower() in (".exr", ".png"):
        raise UsageError(f"-o {out}: relighting an animation writes a folder of frames")
    rt = get_runtime(args.device)
    try:
        try:
            session = DTISession(rt, args.prt)
        except DTIFileError as exc:
            raise UsageError(str(exc)) from None
        frames = parse_frames(args.frames, session.frames)
        out.mkdir(parents=True, exist_ok=True)
        times, t0 = [], time.perf_counter()
        for t in frames:
            layers = session.frame(t, lights)
            times.append(session.last_ms["frame_ms"])
            exr = out / f"frame_{t:05d}.exr"
            write_exr(exr, layers, {"dti": str(args.prt), "frame": str(t),
                                    "lights": "; ".join(args.light or []) or "file"})
            write_png(exr.with_suffix(".png"), layers["beauty"], exposure=args.exposure)
        seconds = time.perf_counter() - t0
    finally:
        rt.close()
    import numpy as np
    summary = {"frames": len(frames), "output": str(out), "lights": len(lights),
               "frame_ms_median": float(np.median(times)), "seconds": seconds,
               "device": rt.name}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{Path(args.prt).name}: {len(frames)} frames under {len(lights)} lights, "
              f"{summary['frame_ms_median']:.1f} ms a frame (median) on {rt.name}")
        print(f"  wrote {out}/frame_NNNNN.exr (direct, indirect, beauty) and .png")
    return 0
