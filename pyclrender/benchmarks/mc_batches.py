"""MC's glossy term in one lattice of n directions against two batches (n0, then n - n0 with
``sample0 = n0``, each its own randomly shifted lattice), as SDRC's hand-over traces its
handed-over pixels: does the split cost accuracy?

Reference-free: each variant is run with ``seeds`` independent seeds, and its per-pixel variance
over them (both are unbiased, so variance is their whole error) is averaged over each material's
glossy pixels, relative as ``bench glossy``'s relMSE (over mu^2 + EPS_REL mean(mu)^2, mu the mean of
all runs). Prints a table a material and overall, with the ratio two / one.

Run as ``python -m pyclrender.benchmarks.mc_batches [SCENE] [--width W] [--n0 N0] [--n N]
[--seeds S]``.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from ..cache.sdrc_lobe import glossy_pixels
from ..integrators.device_scene import DeviceScene
from ..integrators.glossy import compute_gbuffer, glossy_mc
from ..scene import load_scene
from .glossy import EPS_REL, _resolution


def run(rt, scene_name: str, width: int, n0: int, n: int, seeds: int) -> dict:
    """{material name: (relative variance with one lattice, with two batches)}, "all" too."""
    if not 0 < n0 < n:
        raise ValueError(f"need 0 < n0 < n, got n0={n0}, n={n}")
    if seeds < 2:
        raise ValueError(f"a variance needs at least 2 seeds, got {seeds}")
    scene = load_scene(scene_name)
    scene = scene.with_resolution(*_resolution(scene, width))
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    lobed = glossy_pixels(scene.material_records(), g)
    one, two = [], []
    for s in range(seeds):
        one.append(glossy_mc(ds, g, n, seed=1000 + s, stratified=True).image.reshape(-1, 3))
        a = glossy_mc(ds, g, n0, seed=2000 + s, stratified=True).image.reshape(-1, 3)
        b = glossy_mc(ds, g, n - n0, seed=2000 + s, sample0=n0,
                      stratified=True).image.reshape(-1, 3)
        two.append((n0 * a + (n - n0) * b) / n)
    one = np.array(one)[:, lobed].mean(-1)
    two = np.array(two)[:, lobed].mean(-1)
    mu = np.concatenate([one, two]).mean(0)
    den = mu ** 2 + EPS_REL * mu.mean() ** 2
    v1, v2 = one.var(0, ddof=1) / den, two.var(0, ddof=1) / den
    mat = g.material[lobed]
    out = {scene.materials[mi].name: (float(v1[mat == mi].mean()), float(v2[mat == mi].mean()))
           for mi in np.unique(mat)}
    out["all"] = (float(v1.mean()), float(v2.mean()))
    return out


def main(argv=None) -> int:
    from ..device import get_runtime

    ap = argparse.ArgumentParser(prog="python -m pyclrender.benchmarks.mc_batches",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("scene", nargs="?", default="gloss-ladder")
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--n0", type=int, default=96)
    ap.add_argument("--n", type=int, default=284)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--device", default=None)
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = run(get_runtime(a.device), a.scene, a.width, a.n0, a.n, a.seeds)
    print(f"{a.scene} at {a.width} px, n0 {a.n0}, n {a.n}, {a.seeds} seeds "
          f"({time.perf_counter() - t0:.0f} s)")
    print(f"{'material':18s} {'one lattice':>12s} {'two batches':>12s} {'two / one':>10s}")
    for name, (v1, v2) in res.items():
        print(f"{name:18s} {v1:12.3e} {v2:12.3e} {v2 / v1:10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
