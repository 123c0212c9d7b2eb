"""Converged references for ``bench glossy``, cached on disk with their sample counts.

A reference holds
- the glossy term at pixel centres by MC with many rays per point (:func:`glossy_mc`, the very
  definition every method estimates), kept as two independent halves so that its own noise can be
  estimated (and reported as the floor under every measured error);
- the path tracer's ``beauty`` and ``glossy_indirect`` layers (pixel-averaged), which give the
  non-glossy part of the image that every method shares.

Its seeds are derived from the run's seed but differ from it, so no method shares random numbers
with the reference (an MC run with the same seed would otherwise repeat the reference's first
samples and look better than it is).

The cache key is the scene's name and content digest, the resolution, the seed, the path depth and
the code version (a hash of the programs a reference runs, ``glossy.cl`` and ``render.cl``, with
every header they include): a change there invalidates every reference, a change to another
method's kernels (``sdrc.cl``, ``shrc.cl``, ...) does not. A cached reference with enough
samples is reused; one with fewer is extended (more samples of the same streams, so the result
equals a fresh one with the larger count).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from ..device import kernel_dir
from ..imageio import atomic_path, read_exr, write_exr
from ..integrators.device_scene import DeviceScene
from ..integrators.glossy import GBuffer, glossy_mc
from ..integrators.pathtracer import DEFAULT_MAX_DEPTH, PathTracer

FORMAT_VERSION = 1
# Rays per point and launch: bounds one kernel launch (drivers' watchdogs) and paces progress.
_RAYS_PER_LAUNCH = 256
_SEED_MASK = (1 << 64) - 1
_SALTS = {"glossy_a": 0x9E3779B97F4A7C15, "glossy_b": 0xC2B2AE3D27D4EB4F,
          "beauty": 0x165667B19E3779F9}


def reference_seed(seed: int, purpose: str) -> int:
    """The seed of one part of the reference: ``seed`` xor a fixed odd constant per part."""
    return (int(seed) ^ _SALTS[purpose]) & _SEED_MASK


# The programs a reference runs: glossy_mc and the G-buffer (glossy.cl), the path tracer's layers
# (render.cl).
REFERENCE_PROGRAMS = ("glossy.cl", "render.cl")

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)


def kernel_files(folder: Path, entries) -> list:
    """``entries`` and every file they include (``#include "..."``, transitively), sorted by name;
    an include that is not in ``folder`` is an error."""
    seen, todo = set(), list(entries)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = folder / name
        if not path.is_file():
            raise FileNotFoundError(f"kernel source {path} not found (included by the reference's "
                                    f"programs {', '.join(entries)})")
        seen.add(name)
        todo.extend(_INCLUDE.findall(path.read_text()))
    return [folder / n for n in sorted(seen)]


def kernel_hash(folder=None, entries=None) -> str:
    """SHA-256 (hex) over the names and contents of kernel sources in ``folder`` (default: the
    kernels the device builds from): the programs ``entries`` and what they include, or with
    ``entries=None`` every ``.cl`` and ``.h`` file there."""
    folder = Path(folder) if folder is not None else kernel_dir()
    if entries is None:
        files = sorted(p for p in folder.iterdir() if p.suffix in (".cl", ".h") and p.is_file())
    else:
        files = kernel_files(folder, entries)
    h = hashlib.sha256()
    for p in files:
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def code_version() -> str:
    """The code version a reference is keyed by: the hash of the programs it runs."""
    return kernel_hash(entries=REFERENCE_PROGRAMS)


def _digest(h, value) -> None:
    if isinstance(value, np.ndarray):
        h.update(str((value.dtype.str, value.shape)).encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        h.update(type(value).__name__.encode())
        for f in dataclasses.fields(value):
            h.update(f.name.encode())
            _digest(h, getattr(value, f.name))
    elif isinstance(value, (list, tuple)):
        h.update(b"[")
        for v in value:
            _digest(h, v)
        h.update(b"]")
    else:
        h.update(repr(value).encode())


def scene_digest(scene) -> str:
    """SHA-256 (hex) of a scene's geometry, materials, lights and camera."""
    h = hashlib.sha256()
    _digest(h, scene)
    return h.hexdigest()


def default_cache_dir() -> Path:
    """``$PYCLRENDER_CACHE_DIR``, else ``$XDG_CACHE_HOME/pyclrender``, else ``~/.cache/pyclrender``;
    references go in its ``glossy-references`` folder."""
    root = os.environ.get("PYCLRENDER_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = os.path.join(xdg, "pyclrender") if xdg else os.path.join(
            os.path.expanduser("~"), ".cache", "pyclrender")
    return Path(root) / "glossy-references"


@dataclass
class GlossyReference:
    """A converged reference; images are (H, W, 3) float32.

    ``added_rays_per_point`` and ``added_spp`` say what this call computed (0 and 0 when the cache
    held enough), ``seconds`` how long that took.
    """

    glossy: np.ndarray
    glossy_a: np.ndarray
    glossy_b: np.ndarray
    rays_a: int
    rays_b: int
    beauty: np.ndarray
    pt_glossy: np.ndarray
    spp: int
    key: dict
    path: Path
    added_rays_per_point: int = 0
    added_spp: int = 0
    seconds: float = 0.0

    @property
    def rays_per_point(self) -> int:
        return self.rays_a + self.rays_b

    def noise_variance(self) -> np.ndarray:
        """Per-pixel estimate of the variance of ``glossy`` (one degree of freedom a channel):
        Var(A - B) = s^2 (1/n_a + 1/n_b) and Var(mean) = s^2 / (n_a + n_b)."""
        if self.rays_a == 0 or self.rays_b == 0:
            return np.full(self.glossy.shape, np.inf, np.float32)
        diff2 = (self.glossy_a.astype(np.float64) - self.glossy_b) ** 2
        scale = (1.0 / self.rays_per_point) / (1.0 / self.rays_a + 1.0 / self.rays_b)
        return (diff2 * scale).astype(np.float32)


def reference_key(scene, seed: int, max_depth: int = DEFAULT_MAX_DEPTH) -> dict:
    cam = scene.camera
    return {"format": FORMAT_VERSION, "scene": scene.name, "scene_digest": scene_digest(scene),
            "width": cam.width, "height": cam.height, "seed": int(seed),
            "max_depth": int(max_depth), "code_version": code_version()}


def reference_folder(cache_dir, key: dict) -> Path:
    blob = json.dumps(key, sort_keys=True).encode()
    tag = hashlib.sha256(blob).hexdigest()[:16]
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in key["scene"])[:40]
    return Path(cache_dir) / f"{safe}-{key['width']}x{key['height']}-s{key['seed']}-{tag}"


def _load(folder: Path, key: dict) -> Optional[dict]:
    """The cached arrays and counts, or None when absent or not for this key."""
    meta_path, exr_path = folder / "meta.json", folder / "reference.exr"
    if not (meta_path.is_file() and exr_path.is_file()):
        return None
    try:
        meta = json.loads(meta_path.read_text())
        layers, _ = read_exr(exr_path)
    except (OSError, ValueError):
        return None
    if meta.get("key") != key:
        return None
    shape = (key["height"], key["width"], 3)
    names = ("glossy_a", "glossy_b", "beauty", "pt_glossy")
    if any(layers.get(n) is None or layers[n].shape != shape for n in names):
        return None
    return {"meta": meta, **{n: layers[n] for n in names}}


def _save(folder: Path, key: dict, ref: GlossyReference, extra: dict) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    write_exr(folder / "reference.exr",
              {"glossy": ref.glossy, "glossy_a": ref.glossy_a, "glossy_b": ref.glossy_b,
               "beauty": ref.beauty, "pt_glossy": ref.pt_glossy},
              {"scene": key["scene"], "rays_a": ref.rays_a, "rays_b": ref.rays_b,
               "spp": ref.spp, "code_version": key["code_version"]})
    meta = {"key": key, "rays_a": ref.rays_a, "rays_b": ref.rays_b, "spp": ref.spp, **extra}
    with atomic_path(folder / "meta.json") as tmp:  # written last: it marks the EXR complete
        Path(tmp).write_text(json.dumps(meta, indent=2))


def _extend_glossy(dscene, gbuf, mean, have: int, want: int, seed: int, max_depth: int,
                   report: Callable[[int], None]) -> np.ndarray:
    """The mean of ``want`` samples per point given the mean of the first ``have``."""
    total = mean.astype(np.float64) * have
    done = have
    while done < want:
        step = min(_RAYS_PER_LAUNCH, want - done)
        r = glossy_mc(dscene, gbuf, step, seed=seed, sample0=done, max_depth=max_depth)
        total += r.image.astype(np.float64) * step
        done += step
        report(step)
    return (total / max(want, 1)).astype(np.float32)


def glossy_reference(dscene: DeviceScene, gbuf: GBuffer, rays_per_point: int, spp: int,
                     seed: int = 0, cache_dir=None, max_depth: int = DEFAULT_MAX_DEPTH,
                     progress: Optional[Callable[[str], None]] = None) -> GlossyReference:
    """The reference for ``dscene`` at the pixel centres of ``gbuf``, from the cache if it holds
    enough samples, else computed (or extended) and stored.

    Parameters
    ----------
    rays_per_point : int >= 2
        MC rays per shading point of the glossy reference (split between its two halves).
    spp : int >= 1
        Path-tracer samples per pixel of the beauty reference.
    cache_dir : path, optional
        Default :func:`default_cache_dir`.
    """
    for name, v, low in (("rays_per_point", rays_per_point, 2), ("spp", spp, 1)):
        if isinstance(v, bool) or int(v) != v or not low <= int(v) <= 1 << 24:
            raise ValueError(f"{name} must be an integer in [{low}, 2**24], got {v!r}")
    rays_per_point, spp = int(rays_per_point), int(spp)
    scene = dscene.scene
    if (gbuf.width, gbuf.height) != (scene.camera.width, scene.camera.height):
        raise ValueError(f"gbuf is {gbuf.width}x{gbuf.height} but the scene's camera is "
                         f"{scene.camera.width}x{scene.camera.height}")
    say = progress or (lambda msg: None)
    key = reference_key(scene, seed, max_depth)
    folder = reference_folder(cache_dir if cache_dir is not None else default_cache_dir(), key)
    cached = _load(folder, key)
    h, w = gbuf.height, gbuf.width
    zeros = np.zeros((h, w, 3), np.float32)
    if cached is None:
        have_a = have_b = have_spp = 0
        ga, gb, beauty, pt_glossy = zeros, zeros, zeros, zeros
    else:
        m = cached["meta"]
        have_a, have_b, have_spp = int(m["rays_a"]), int(m["rays_b"]), int(m["spp"])
        ga, gb = cached["glossy_a"], cached["glossy_b"]
        beauty, pt_glossy = cached["beauty"], cached["pt_glossy"]
    want_a = max(have_a, (rays_per_point + 1) // 2)
    want_b = max(have_b, rays_per_point // 2)
    want_spp = max(have_spp, spp)
    added = (want_a - have_a) + (want_b - have_b)
    t0 = time.perf_counter()
    if added:
        say(f"reference: glossy term, {want_a + want_b} rays per point "
            f"({have_a + have_b} cached) in {folder}")
        done = [0]

        def report(step):  # about ten lines however long it takes
            before = done[0] * 10 // added
            done[0] += step
            if done[0] * 10 // added > before:
                say(f"reference: glossy {done[0]}/{added} rays per point")
        ga = _extend_glossy(dscene, gbuf, ga, have_a, want_a, reference_seed(seed, "glossy_a"),
                            max_depth, report)
        gb = _extend_glossy(dscene, gbuf, gb, have_b, want_b, reference_seed(seed, "glossy_b"),
                            max_depth, report)
    if want_spp > have_spp:
        say(f"reference: path tracing to {want_spp} spp ({have_spp} cached)")
        pt = PathTracer(dscene.rt, scene, seed=reference_seed(seed, "beauty"),
                        max_depth=max_depth, device_scene=dscene)
        pt.spp = have_spp  # passes continue the pixel streams at sample index have_spp
        layers = pt.run(spp=want_spp - have_spp).layers  # new samples' sum / want_spp
        keep = have_spp / want_spp
        beauty = (beauty.astype(np.float64) * keep + layers["beauty"]).astype(np.float32)
        pt_glossy = (pt_glossy.astype(np.float64) * keep
                     + layers["glossy_indirect"]).astype(np.float32)
    seconds = time.perf_counter() - t0
    n = want_a + want_b
    glossy = ((ga.astype(np.float64) * want_a + gb.astype(np.float64) * want_b)
              / max(n, 1)).astype(np.float32)
    ref = GlossyReference(glossy, ga, gb, want_a, want_b, beauty, pt_glossy, want_spp, key,
                          folder, added, want_spp - have_spp, seconds)
    if added or want_spp > have_spp:
        prior = cached["meta"].get("seconds", 0.0) if cached else 0.0
        _save(folder, key, ref, {"device": dscene.rt.name,
                                 "seconds": float(prior) + seconds})
    return ref


def auto_reference_rays(effort_at_max_budget: float, factor: float, minimum: int) -> int:
    """Rays per point for a reference ``factor`` times MC's largest effort, rounded up to a power
    of two (so runs with nearby budgets share one cached reference)."""
    want = max(float(minimum), factor * float(effort_at_max_budget), 2.0)
    return 1 << int(math.ceil(math.log2(want)))
