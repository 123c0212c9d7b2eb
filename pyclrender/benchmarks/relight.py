"""``bench relight``: milliseconds a relit frame takes under a rotating environment, and what a
camera move costs, for diffuse and glossy transfer and the glossy transfer's LPCA compression.

The transfer and its compression are computed on first use and kept in a cache folder (default
``~/.cache/pyclrender/relight``, or ``$PYCLRENDER_CACHE``, or ``$XDG_CACHE_HOME/pyclrender``),
named after the mesh's hash and the settings, so later runs only measure.
"""
from __future__ import annotations

import os
import statistics
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from ..device import Runtime
from ..prt.compressed import compress_to_folder, load_compressed
from ..prt.mesh import load_prt_mesh
from ..prt.spec import TransferSpec
from ..prt.storage import TransferFileError, load_transfer, precompute_to_folder
from ..relight.orbit import framing_camera, orbit
from ..relight.session import RelightSession

COLUMNS = ("mesh", "type", "order", "form", "clusters", "components", "width", "height", "device",
           "frame_ms", "fps", "camera_move_ms", "lighting_ms", "kernels_ms", "readback_ms",
           "frames", "lpca_iterations", "lpca_init", "background_step", "kernel_ms")


def cache_dir() -> Path:
    """Where computed transfer and compression are kept between runs."""
    if os.environ.get("PYCLRENDER_CACHE"):
        return Path(os.environ["PYCLRENDER_CACHE"]) / "relight"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "pyclrender" / "relight"


def cached_transfer(rt: Runtime, mesh_path: Path, spec: TransferSpec, cache: Path,
                    log: Callable[[str], None]) -> Path:
    """``cache/MESH-HASH-KIND-oL-sS[-MATERIAL].prt``, computed (or resumed) when missing."""
    mesh = load_prt_mesh(mesh_path)
    mat = "" if spec.kind == "diffuse" else "-" + spec.material.replace(":", "")
    out = cache / (f"{Path(mesh_path).stem}-{mesh.digest()[:12]}-{spec.kind}-o{spec.order}"
                   f"-s{spec.samples}{mat}.prt")
    try:
        load_transfer(out, mesh=mesh)
        return out
    except TransferFileError:
        pass
    log(f"computing {out.name} (first use; cached in {cache})")
    cache.mkdir(parents=True, exist_ok=True)
    return precompute_to_folder(rt, mesh, spec, out, log=log)


def cached_compression(rt: Runtime, prt: Path, k: int, n: int, max_iter: int, init: str,
                       cache: Path, log: Callable[[str], None]) -> Path:
    out = cache / f"{prt.stem}-k{k}-n{n}-{init}-i{max_iter}.cpca"
    if (out / "meta.json").is_file():
        return out
    log(f"compressing {prt.name} to {out.name}: k={k}, n={n}, {init} seeding, at most {max_iter} "
        "LPCA iterations (first use)")
    return compress_to_folder(load_transfer(prt), out, k, n, init=init, max_iter=max_iter,
                              rt=rt, log=log,
                              on_iteration=lambda s, r: log(f"  iteration {s.iteration}: "
                                                            f"{r['seconds']:.1f} s"))


def time_session(session: RelightSession, light: np.ndarray, frames: int, moves: int) -> dict:
    """The median frame of ``frames`` (the environment turned 360 / frames degrees each; its
    stage times, which add up to its total) and the median of ``moves`` orbit steps of 10
    degrees."""
    for i in range(2):                              # warm-up: kernel builds, first touches
        session.frame(light, rotation_deg=7.0 * i)
    timings = [session.frame(light, rotation_deg=360.0 * i / frames).timings
               for i in range(frames)]
    med = sorted(timings, key=lambda t: t["total_ms"])[(frames - 1) // 2]   # the lower median
    base = session.camera
    moves_ms = []
    for i in range(moves):
        moves_ms.append(1e3 * session.set_camera(orbit(base, yaw=10.0 * (i + 1))))
    session.set_camera(base)
    # per-kernel wall ms, mean of a second pass with every launch waited for (kept apart from
    # the frame times above, which let the queue run freely)
    session.kernel_ms = {}
    for i in range(frames):
        session.frame(light, rotation_deg=360.0 * i / frames)
    kernel_ms = ";".join(f"{k}={v / frames:.2f}" for k, v in session.kernel_ms.items())
    session.kernel_ms = None
    return {"kernel_ms": kernel_ms, "frame_ms": med["total_ms"], "fps": 1e3 / med["total_ms"],
            "camera_move_ms": statistics.median(moves_ms), "lighting_ms": med["lighting_ms"],
            "kernels_ms": med["kernels_ms"], "readback_ms": med["readback_ms"], "frames": frames}


def bench_relight(rt: Runtime, mesh_path: Path, light_for: Callable[[int], np.ndarray],
                  sizes: Sequence[tuple], order: int = 5, samples: int = 256,
                  clusters: int = 256, components: int = 8, lpca_iter: int = 3,
                  lpca_init: str = "random", frames: int = 30, moves: int = 3,
                  fold: bool = True, cache: Optional[Path] = None, background_step: int = 1,
                  progress: Callable[[str], None] = lambda s: None) -> list:
    """Rows of :data:`COLUMNS`: diffuse .prt, glossy .prt and glossy .cpca at every size."""
    cache = Path(cache) if cache is not None else cache_dir()
    diffuse = cached_transfer(rt, mesh_path, TransferSpec(kind="diffuse", order=order,
                                                          samples=samples), cache, progress)
    glossy = cached_transfer(rt, mesh_path, TransferSpec(
        kind="glossy", order=order, samples=samples, material="phong:20", albedo=0.2,
        specular=0.8), cache, progress)
    cpca = cached_compression(rt, glossy, clusters, components, lpca_iter, lpca_init, cache,
                              progress)
    rows = []
    for path, loader in ((diffuse, load_transfer), (glossy, load_transfer),
                         (cpca, load_compressed)):
        data = loader(path)
        session = None
        for w, h in sizes:
            cam = framing_camera(data.mesh.vertices, 40.0, w, h)
            if session is None:
                session = RelightSession(rt, data, cam, fold=fold,
                                         background_step=background_step)
            else:
                session.set_camera(cam)
            d = session.describe()
            progress(f"timing {d['type']} {d['form']} at {w}x{h}")
            row = {"mesh": Path(mesh_path).name, "type": d["type"], "order": d["order"],
                   "form": d["form"], "clusters": d["clusters"], "components": d["components"],
                   "width": w, "height": h, "device": rt.name,
                   "background_step": background_step}
            row.update(time_session(session, light_for(d["order"]), frames, moves))
            if d["form"] == "cpca":
                row.update({"lpca_iterations": int(data.meta["iterations"]),
                            "lpca_init": data.meta["init"]})
            rows.append(row)
        del session, data
    return rows


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m pyclrender.benchmarks.relight [--sizes WxH,..] [--background-steps 1,4]
    [--frames N] [--device D]``: ``bench relight``'s rows (default mesh, map and cache) for each
    background step, side by side in one run, with the per-kernel times."""
    import argparse

    from ..device import get_runtime
    from ..prt.lighting import parse_environment
    ap = argparse.ArgumentParser(prog="python -m pyclrender.benchmarks.relight")
    ap.add_argument("--sizes", default="640x360,1280x720")
    ap.add_argument("--background-steps", default="1,4")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--device", default="pocl")
    ap.add_argument("--mesh", default="../shared/data/meshes/horse.ply")
    ap.add_argument("--env", default="../shared/data/envmaps/noon_grass_1k.hdr")
    a = ap.parse_args(argv)
    try:
        sizes = [tuple(int(v) for v in t.split("x")) for t in a.sizes.split(",")]
        steps = [int(v) for v in a.background_steps.split(",")]
    except ValueError:
        ap.error(f"--sizes {a.sizes!r} / --background-steps {a.background_steps!r}: "
                 "WxH,... and integers")
    rt = get_runtime(a.device)
    light, _ = parse_environment(a.env, 8)
    for step in steps:
        for row in bench_relight(rt, Path(a.mesh), lambda order: light[:order * order], sizes,
                                 frames=a.frames, moves=1, background_step=step):
            print(f"step {step} {row['type']:7s} {row['form']:4s} {row['width']}x{row['height']}"
                  f" frame {row['frame_ms']:.1f} ms ({row['fps']:.1f} fps; lighting "
                  f"{row['lighting_ms']:.2f}, kernels {row['kernels_ms']:.1f}, readback "
                  f"{row['readback_ms']:.2f}) | {row['kernel_ms']}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
