"""``bench dti``: the adaptive direct-to-indirect precompute at several explored fractions, relit
under lights never used to tune anything, against (a) the dense tensor streamed in blocks
(compression and reconstruction error alone) and (b) the path tracer's direct + one bounce
(total error, gather discretisation included; the path tracer's own noise, estimated from two
independent halves, is subtracted from the squared error); flicker; frame time; storage.

Errors are relative RMSE of the relit indirect over all frames and pixels of a light's sequence
(sqrt(sum |a - r|^2 / sum |r|^2)); ``relrmse_dense`` is the mean over lights, ``_worst_light`` the
largest, ``_moving_region`` over pixels on or within 3 pixels of a moving object; ``flicker`` is
the RMS frame-to-frame change of the error relative to the RMS frame, mean over lights.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from ..animation.dense import dense_indirect
from ..animation.lights import parse_light
from ..animation.precompute import Settings, precompute_animation
from ..animation.reference import path_traced_one_bounce
from ..animation.samples import GATHER_SAMPLER
from ..animation.session import DTISession
from ..device import Runtime
from .csvout import write_csv

COLUMNS = ["scene", "frames", "width", "height", "gathers", "explored_fraction",
           "computed_fraction", "clusters", "components", "precompute_s", "rays",
           "relrmse_dense", "relrmse_dense_worst_light", "relrmse_moving_region",
           "relrmse_path", "flicker", "frame_ms", "storage_mb"]

# Never used while tuning the precompute (that used other positions, colours and cones).
BENCH_LIGHTS = ["spot:pos=-0.35,0.95,0.3:dir=0.25,-1,-0.2:cone=35:falloff=10:color=9,8,6",
                "area:pos=0.55,0.4,0.1:dir=-1,-0.6,0:size=0.45,0.35:color=6,7,9",
                "point:pos=-0.2,0.3,0.75:color=1.5,1.2,1.0"]

SETTINGS = {"quick": {"width": 64, "height": 36, "gathers": 512, "frames": "0:23:3",
                      "explore": [0.01, 0.03, 0.1], "path_frames": 2, "spp": 512},
            # sized to run in about 8 minutes on 2 idle cores (the 320 x 180 x 4096 x 24
            # takes hours there: see the report); --width/--height/--gathers/--frames override
            "full": {"width": 96, "height": 54, "gathers": 1024, "frames": "0:23:2",
                     "explore": [0.01, 0.03], "path_frames": 2, "spp": 512}}


def _frames(text: str, all_frames: list) -> list:
    parts = [int(x) for x in text.split(":")]
    a, b = parts[0], parts[1]
    step = parts[2] if len(parts) > 2 else 1
    return [t for t in range(a, b + 1, step) if t in all_frames]


def _moving_mask(session: DTISession, t: int) -> np.ndarray:
    from scipy.ndimage import binary_dilation

    anim = session.scene.animation
    moving = [i for i, s in enumerate(session.scene.shapes) if anim and s.name in anim.shapes]
    views = session.store.load(f"views_{session.aliases.get(t, t):05d}.npy")
    shape = views["shape"].reshape(session.height, session.width)
    return binary_dilation(np.isin(shape, moving), iterations=3)


def _errors(got: dict, ref: dict, masks: dict, frames: list) -> dict:
    """Per light: relative RMSE, moving-region RMSE, flicker over the frames."""
    num = sum(float(np.sum((got[t] - ref[t]) ** 2)) for t in frames)
    den = sum(float(np.sum(ref[t] ** 2)) for t in frames)
    mnum = sum(float(np.sum(((got[t] - ref[t]) ** 2)[masks[t]])) for t in frames)
    mden = sum(float(np.sum((ref[t] ** 2)[masks[t]])) for t in frames)
    diffs = [((got[b] - ref[b]) - (got[a] - ref[a])) for a, b in zip(frames, frames[1:])]
    fl = (np.sqrt(np.mean([np.mean(d ** 2) for d in diffs])) /
          max(np.sqrt(np.mean([np.mean(ref[t] ** 2) for t in frames])), 1e-30)) if diffs else 0.0
    return {"rel": np.sqrt(num / max(den, 1e-30)), "moving": np.sqrt(mnum / max(mden, 1e-30)),
            "flicker": float(fl)}


def bench_dti(rt: Runtime, scene_name: str, out: Path, quick: bool = True,
              overrides: Optional[dict] = None, log: Callable[[str], None] = print) -> list:
    """Run the benchmark; writes ``out/dti.csv`` and ``out/dti.png`` and returns the rows."""
    from ..scene import load_scene

    cfg = dict(SETTINGS["quick" if quick else "full"], **(overrides or {}))
    scene = load_scene(scene_name)
    if scene.animation is None:
        raise ValueError(f"{scene_name}: not an animated scene")
    frames = _frames(cfg["frames"], list(scene.animation.frames))
    lights = [[parse_light(s)] for s in BENCH_LIGHTS]
    cache = out / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    tag = f"{scene.name}_{cfg['width']}x{cfg['height']}_{cfg['gathers']}_{frames[0]}-" \
          f"{frames[-1]}-{len(frames)}_{GATHER_SAMPLER}"
    rows, sessions = [], {}
    for explore in cfg["explore"]:
        path = cache / f"{tag}_e{explore:g}.dti"
        t0 = time.perf_counter()
        settings = Settings(frames, cfg["width"], cfg["height"], cfg["gathers"],
                            explore=explore)
        store = precompute_animation(rt, scene, path, settings, source=scene_name)
        log(f"  precomputed explore={explore:g} in {time.perf_counter() - t0:.1f} s "
            f"(computed {100 * store.meta['summary']['computed_fraction']:.2f}%)")
        sessions[explore] = DTISession(rt, path, scene=scene)
    first = sessions[cfg["explore"][0]]
    masks = {t: _moving_mask(first, t) for t in frames}
    # (a) the dense tensor, streamed in blocks; its relit images cached as the tensor is not
    dense_file = cache / f"{tag}_dense.npz"
    if dense_file.is_file():
        z = np.load(dense_file)
        dense = {(i, t): z[f"l{i}_f{t}"] for i in range(len(lights)) for t in frames}
        dense_rays = int(z["rays"])
    else:
        dense, dense_rays, t0 = {}, 0, time.perf_counter()
        for t in frames:
            imgs, r = dense_indirect(first, lights, t)
            dense_rays += r
            for i, img in enumerate(imgs):
                dense[i, t] = img
        from ..imageio.atomic import atomic_path
        with atomic_path(dense_file) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, rays=dense_rays,
                         **{f"l{i}_f{t}": v for (i, t), v in dense.items()})
        log(f"  dense tensor streamed in {time.perf_counter() - t0:.1f} s ({dense_rays:,} rays)")
    # (b) the path tracer on a few frames, as two independent halves: their difference estimates
    # the reference's own noise, which is subtracted from the squared errors (as bench glossy)
    pick = [frames[int(round(x))] for x in np.linspace(0, len(frames) - 1, cfg["path_frames"])]
    halves = {}
    pt_file = cache / f"{tag}_path{cfg['spp']}_centres.npz"   # pixel-centre references
    if pt_file.is_file():
        z = np.load(pt_file)
        halves = {(i, t, h): z[f"l{i}_f{t}_h{h}"] for i in range(len(lights)) for t in pick
                  for h in (0, 1)}
    else:
        t0 = time.perf_counter()
        for t in pick:
            fs = scene.with_resolution(cfg["width"], cfg["height"]).at_frame(t)
            for i, ls in enumerate(lights):
                for h in (0, 1):
                    halves[i, t, h] = path_traced_one_bounce(rt, fs, ls, t, cfg["spp"] // 2,
                                                             seed=1 + h)["indirect"]
        from ..imageio.atomic import atomic_path
        with atomic_path(pt_file) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **{f"l{i}_f{t}_h{h}": v for (i, t, h), v in halves.items()})
        log(f"  path tracer references in {time.perf_counter() - t0:.1f} s")
    path_ref = {(i, t): 0.5 * (halves[i, t, 0] + halves[i, t, 1])
                for i in range(len(lights)) for t in pick}
    noise = {i: sum(float(np.sum((halves[i, t, 0] - halves[i, t, 1]) ** 2)) / 4 for t in pick)
             for i in range(len(lights))}

    def path_error(got: dict, i: int) -> float:
        num = sum(float(np.sum((got[t] - path_ref[i, t]) ** 2)) for t in pick)
        den = sum(float(np.sum(path_ref[i, t] ** 2)) for t in pick)
        return float(np.sqrt(max(num - noise[i], 0.0) / max(den, 1e-30)))

    for explore, session in sessions.items():
        errs, p_errs, ms = [], [], []
        for i, ls in enumerate(lights):
            got = {}
            for t in frames:
                got[t] = session.frame(t, ls)["indirect"]
                session.frame(t, ls)                              # timed when warm
                ms.append(session.last_ms["frame_ms"])
            errs.append(_errors(got, {t: dense[i, t] for t in frames}, masks, frames))
            p_errs.append(path_error(got, i))
        sm = session.store.meta["summary"]
        rows.append({"scene": scene.name, "frames": len(frames), "width": cfg["width"],
                     "height": cfg["height"], "gathers": cfg["gathers"],
                     "explored_fraction": sm["explored_fraction"],
                     "computed_fraction": sm["computed_fraction"], "clusters": sm["clusters"],
                     "components": sm["components"], "precompute_s": sm["precompute_s"],
                     "rays": sm["rays"],
                     "relrmse_dense": float(np.mean([e["rel"] for e in errs])),
                     "relrmse_dense_worst_light": float(np.max([e["rel"] for e in errs])),
                     "relrmse_moving_region": float(np.mean([e["moving"] for e in errs])),
                     "relrmse_path": float(np.mean(p_errs)),
                     "flicker": float(np.mean([e["flicker"] for e in errs])),
                     "frame_ms": float(np.median(ms)), "storage_mb": sm["storage_mb"]})
    # the dense tensor's own distance to the path tracer: the gather discretisation alone
    dense_path = float(np.mean([path_error({t: dense[i, t] for t in pick}, i)
                                for i in range(len(lights))]))
    rows.append({"scene": scene.name, "frames": len(frames), "width": cfg["width"],
                 "height": cfg["height"], "gathers": cfg["gathers"], "explored_fraction": 1.0,
                 "computed_fraction": dense_rays / (len(frames) * cfg["width"] * cfg["height"]
                                                    * cfg["gathers"]),
                 "rays": dense_rays, "relrmse_dense": 0.0, "relrmse_path": dense_path})
    write_csv(out / "dti.csv", rows, COLUMNS)
    chart(out / "dti.png", rows)
    (out / "dti.json").write_text(json.dumps({"settings": cfg, "lights": BENCH_LIGHTS,
                                              "path_frames": pick}, indent=2))
    return rows


def chart(path: Path, rows: list) -> None:
    """Error against precompute time, one curve per setting (resolution x gathers)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..imageio.atomic import atomic_path

    fig, ax = plt.subplots(figsize=(6, 4))
    groups = {}
    for r in rows:
        if r.get("precompute_s") in (None, ""):
            continue
        groups.setdefault(f"{r['width']}x{r['height']}, {r['gathers']} gathers", []).append(r)
    for name, rs in groups.items():
        rs = sorted(rs, key=lambda r: r["precompute_s"])
        ax.plot([r["precompute_s"] for r in rs], [100 * r["relrmse_dense"] for r in rs], "o-",
                label=f"{name}: vs dense")
        ax.plot([r["precompute_s"] for r in rs], [100 * r["relrmse_path"] for r in rs], "s--",
                label=f"{name}: vs path tracer")
        for r in rs:
            ax.annotate(f"{100 * r['computed_fraction']:.1f}%", (r["precompute_s"],
                                                                   100 * r["relrmse_dense"]),
                        textcoords="offset points", xytext=(4, 4), fontsize=7)
    ax.set_xlabel("precompute (s)")
    ax.set_ylabel("relative RMSE of relit indirect (%)")
    ax.set_title("animation relighting: error vs precompute (labels: entries traced)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
