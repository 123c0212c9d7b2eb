"""The dense direct-to-indirect tensor against the path tracer, taken apart: what the gather
discretisation's error (``bench dti``'s ``explored_fraction = 1`` row) is made of.

For each gather count and gather seed, the dense tensor's relit indirect (every entry traced, as
``bench dti``'s dense reference, with the same view samples, lights and frames) is compared with
the path tracer's direct + one bounce (pixel centres, two independent halves whose difference is
the reference's own noise, subtracted as in ``bench dti``). Reported per setting, as the mean over
``BENCH_LIGHTS``:

- ``relrmse_path``: the relative RMSE (noise subtracted), as ``bench dti``'s dense row;
- ``bias_mean``: the relative error of the image sum (energy lost or gained);
- ``variance_part``: |a - b| / sqrt(2) over two gather seeds (relative): the discretisation's
  random part; ``bias_part`` = sqrt(relrmse^2 - variance_part^2), the part no seed averages away;
- ``share_*``: shares of the squared error (reference noise included) on pixel classes:
  ``edge`` (the pixel centre lies on an edge of two walls, where a gather in the adjacent wall's
  plane has cos_j = 0 while the path tracer finds that wall at distance 0), ``contact`` (the
  moving objects within 3 cm of the floor),
  ``glossy`` (glossy view samples), ``light`` (the path tracer sees the run-time area light's own
  rectangle there, which the run time does not model as geometry);
- ``relrmse_path_clean``: the relative RMSE without the ``edge`` and ``light`` pixels (artefacts of
  the comparison, not of the transfer).

Run as ``python -m pyclrender.benchmarks.dti_gathers --out DIR [--width W --height H]
[--gathers N ...]``; writes ``DIR/dti_gathers.csv``; path-tracer references are cached in
``DIR/cache`` (they do not depend on the tensor).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..animation.entries import FrameBuffers, row_colour
from ..animation.lights import parse_light
from ..animation.reference import path_traced_one_bounce
from ..animation.samples import gather_frame, gather_samples, view_samples
from ..device import Runtime
from .csvout import write_csv
from .dti import BENCH_LIGHTS

COLUMNS = ["scene", "width", "height", "gathers", "seed", "frames", "spp", "relrmse_path",
           "bias_mean", "variance_part", "bias_part", "share_edge", "share_contact",
           "share_glossy", "share_light", "relrmse_path_clean", "dense_s"]


def path_references(rt: Runtime, scene, lights: list, frames: Sequence[int], spp: int,
                    cache: Path) -> tuple:
    """({(light, t): (H, W, 3) mean of two halves}, {(light, t): noise sum of squares},
    {t: (H, W) depth}), cached by resolution, frames and spp."""
    cam = scene.camera
    f = cache / f"{scene.name}_{cam.width}x{cam.height}_{'-'.join(map(str, frames))}_" \
                f"{spp}_centres.npz"
    if f.is_file():
        z = np.load(f)
        halves = {(i, t, h): z[f"l{i}_f{t}_h{h}"] for i in range(len(lights)) for t in frames
                  for h in (0, 1)}
        depth = {t: z[f"d{t}"] for t in frames}
    else:
        halves, depth = {}, {}
        for t in frames:
            fs = scene.at_frame(t)
            for i, ls in enumerate(lights):
                for h in (0, 1):
                    lay = path_traced_one_bounce(rt, fs, ls, t, spp // 2, seed=1 + h)
                    halves[i, t, h] = lay["indirect"]
                    if i == 1 and h == 0:           # the area light: its rectangle is geometry
                        depth[t] = lay["depth"]
        from ..imageio.atomic import atomic_path
        cache.mkdir(parents=True, exist_ok=True)
        with atomic_path(f) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **{f"l{i}_f{t}_h{h}": v for (i, t, h), v in halves.items()},
                         **{f"d{t}": v for t, v in depth.items()})
    ref = {(i, t): 0.5 * (halves[i, t, 0].astype(np.float64) + halves[i, t, 1])
           for i in range(len(lights)) for t in frames}
    noise = {(i, t): float(np.sum((halves[i, t, 0].astype(np.float64) - halves[i, t, 1]) ** 2)
                           ) / 4 for i in range(len(lights)) for t in frames}
    return ref, noise, depth


def dense_images(rt: Runtime, scene, lights: list, frames: Sequence[int], n_gathers: int,
                 seed: int) -> tuple:
    """({(light, t): (H, W, 3)} relit indirect of the dense tensor, {t: view samples})."""
    g = gather_samples(scene, n_gathers, seed)
    h, w = scene.camera.height, scene.camera.width
    out, views_of = {}, {}
    for t in frames:
        fs = scene.at_frame(t)
        views = view_samples(rt, fs)
        fb = FrameBuffers(rt, fs, views, gather_frame(fs, scene, g))
        rows = np.flatnonzero(fb.vmat >= 0).astype(np.int32)
        G, V = fb.rows(rows)
        T = G.astype(np.float64) * V
        colour = row_colour(fs.materials, views).astype(np.float64)
        for i, ls in enumerate(lights):
            B = fb.direct(ls, t, "gather").astype(np.float64)
            img = np.zeros((len(views), 3))
            img[rows] = colour[rows] * (T @ B)
            out[i, t] = img.reshape(h, w, 3)
        views_of[t] = views.reshape(h, w)
    return out, views_of


def pixel_classes(scene, views: np.ndarray, pt_depth: np.ndarray) -> dict:
    """Boolean (H, W) masks of the classes named in the module's docstring."""
    lo, hi = scene.bounds()
    half = 0.5 * (np.asarray(hi) - np.asarray(lo))
    centre = 0.5 * (np.asarray(hi) + np.asarray(lo))
    on_wall = np.abs(np.abs(views["position"] - centre) - half) < 1e-4 * half.max()
    hit = views["material"] >= 0
    anim = scene.animation
    moving = [i for i, s in enumerate(scene.shapes) if anim and s.name in anim.shapes]
    glossy = [i for i, m in enumerate(scene.materials) if max(m.specular) > 0]
    contact = hit & np.isin(views["shape"], moving) & (views["position"][..., 1] < lo[1] + 0.03)
    light = hit & (np.abs(pt_depth - views["depth"]) > 1e-3 * np.maximum(views["depth"], 1e-6))
    return {"edge": hit & (on_wall.sum(axis=-1) >= 2), "contact": contact,
            "glossy": hit & np.isin(views["material"], glossy), "light": light}


def run(rt: Runtime, scene_name: str, out: Path, width: int, height: int,
        gathers: Sequence[int], seeds: Sequence[int] = (0, 1), frames: Sequence[int] = (0, 21),
        spp: int = 512, log: Callable[[str], None] = print) -> list:
    from ..scene import load_scene

    scene = load_scene(scene_name).with_resolution(width, height)
    lights = [[parse_light(s)] for s in BENCH_LIGHTS]
    t0 = time.perf_counter()
    ref, noise, depth = path_references(rt, scene, lights, frames, spp, out / "cache")
    log(f"  path-tracer references: {time.perf_counter() - t0:.1f} s")
    den = {i: sum(float(np.sum(ref[i, t] ** 2)) for t in frames) for i in range(len(lights))}
    rows = []
    for n in gathers:
        imgs = {}
        for seed in seeds:
            t0 = time.perf_counter()
            got, views = dense_images(rt, scene, lights, frames, n, seed)
            dense_s = time.perf_counter() - t0
            imgs[seed] = got
            masks = {t: pixel_classes(scene, views[t], depth[t]) for t in frames}
            rel, clean, bias, shares = [], [], [], {k: [] for k in masks[frames[0]]}
            for i in range(len(lights)):
                sq = {t: np.sum((got[i, t] - ref[i, t]) ** 2, axis=-1) for t in frames}
                num = sum(float(s.sum()) for s in sq.values())
                nz = sum(noise[i, t] for t in frames)
                rel.append(np.sqrt(max(num - nz, 0.0) / den[i]))
                bias.append(sum(float(np.sum(got[i, t] - ref[i, t])) for t in frames) /
                            sum(float(np.sum(ref[i, t])) for t in frames))
                for k in shares:
                    shares[k].append(sum(float(sq[t][masks[t][k]].sum()) for t in frames) / num)
                keep = {t: ~(masks[t]["edge"] | masks[t]["light"]) for t in frames}
                cnum = sum(float(sq[t][keep[t]].sum()) for t in frames)
                cden = sum(float(np.sum(ref[i, t] ** 2, axis=-1)[keep[t]].sum()) for t in frames)
                frac = cnum / max(num, 1e-300)        # the reference noise, pro rata
                clean.append(np.sqrt(max(cnum - nz * frac, 0.0) / cden))
            row = {"scene": scene.name, "width": width, "height": height, "gathers": n,
                   "seed": seed, "frames": len(frames), "spp": spp,
                   "relrmse_path": float(np.mean(rel)), "bias_mean": float(np.mean(bias)),
                   "relrmse_path_clean": float(np.mean(clean)), "dense_s": dense_s,
                   **{f"share_{k}": float(np.mean(v)) for k, v in shares.items()}}
            rows.append(row)
            log(f"  {width}x{height} {n} gathers seed {seed}: relrmse_path "
                f"{100 * row['relrmse_path']:.2f} % (clean {100 * row['relrmse_path_clean']:.2f}"
                f" %), bias {100 * row['bias_mean']:+.2f} %, shares: " +
                ", ".join(f"{k} {100 * row[f'share_{k}']:.0f} %" for k in shares))
        if len(seeds) > 1:
            a, b = imgs[seeds[0]], imgs[seeds[1]]
            var = float(np.mean([np.sqrt(sum(float(np.sum((a[i, t] - b[i, t]) ** 2))
                                             for t in frames) / 2 / den[i])
                                 for i in range(len(lights))]))
            for r in rows[-len(seeds):]:
                r["variance_part"] = var
                r["bias_part"] = float(np.sqrt(max(r["relrmse_path"] ** 2 - var ** 2, 0.0)))
            log(f"  {n} gathers: variance part {100 * var:.2f} %, bias part "
                f"{100 * rows[-1]['bias_part']:.2f} % (seed {seeds[-1]})")
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "dti_gathers.csv", rows, COLUMNS)
    return rows


def main(argv=None) -> int:
    from ..device import get_runtime

    ap = argparse.ArgumentParser(prog="python -m pyclrender.benchmarks.dti_gathers",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default="cornell-animated")
    ap.add_argument("--out", type=Path, default=Path("bench-dti-gathers"))
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--height", type=int, default=36)
    ap.add_argument("--gathers", type=int, nargs="+", default=[512, 4096])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--frames", type=int, nargs="+", default=[0, 21])
    ap.add_argument("--spp", type=int, default=512)
    ap.add_argument("--device", default=None)
    a = ap.parse_args(argv)
    run(get_runtime(a.device), a.scene, a.out, a.width, a.height, a.gathers, a.seeds,
        a.frames, a.spp)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
