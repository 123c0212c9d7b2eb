"""Our path tracer against Mitsuba 3 on the same scene file, camera, resolution and spp.

Mitsuba (the optional ``[mitsuba]`` extra) loads the same XML with the same parameters; its
sensor is replaced by one made from *our* camera with a box filter (the only one we have), so
the two images are of the same thing pixel for pixel. Each renderer renders twice with different
seeds: the mean of the two is compared, and their difference measures each one's per-pixel noise
at that sample count.

Figures (on luminance):
  mean_rel_diff  |mean(ours) - mean(mitsuba)| / mean(mitsuba), over the image (and, as
                 mean_rel_diff_quiet, over the pixels the noise ratio uses: a light seen directly
                 in a few pixels makes the whole image's mean as noisy as those pixels);
  p95_block      95th percentile over 8x8 blocks of |ours - mitsuba| / mitsuba (block means);
  noise_ratio    our per-pixel noise over Mitsuba's at equal spp (root-mean-square of the
                 seed-to-seed differences), on the pixels not directly lit by a light (the
                 brightest 1 % of Mitsuba's image are left out; both are noiseless there).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from ..device import Runtime
from ..integrators.pathtracer import DEFAULT_MAX_DEPTH, PathTracer
from ..scene import load_scene

LUMA = np.array([0.2126, 0.7152, 0.0722])
_VARIANT = None


def mitsuba_status() -> tuple:
    """(available, variant or the reason it is not).

    ``scalar_rgb`` unless ``PYCLRENDER_MITSUBA_VARIANT`` names another (``llvm_ad_rgb``, the
    fast one, needs a libLLVM that Dr.Jit can compile with: LLVM 14-16 abort the process on
    ``fminimum``, LLVM 19 works; point ``DRJIT_LIBLLVM_PATH`` at it). The choice is not probed
    by default because a bad libLLVM aborts instead of raising.
    """
    global _VARIANT
    if _VARIANT is not None:
        return True, _VARIANT
    try:
        import mitsuba as mi
    except ImportError as exc:
        return False, f"Mitsuba 3 is not installed (pip install 'pyclrender[mitsuba]'): {exc}"
    wanted = os.environ.get("PYCLRENDER_MITSUBA_VARIANT")
    for variant in [wanted or "scalar_rgb"]:
        try:
            mi.set_variant(variant)
            _VARIANT = variant
            return True, variant
        except Exception as exc:  # a missing libLLVM raises ImportError or RuntimeError
            reason = f"Mitsuba variant {variant} is unusable: {exc}"
    return False, reason


@dataclass
class Render:
    images: list            # two (H, W, 3) float64 renders with different seeds
    seconds: float          # the second render's time (the first one warms up / compiles)
    spp: int
    label: str
    extra: dict = field(default_factory=dict)

    @property
    def mean(self) -> np.ndarray:
        return 0.5 * (self.images[0] + self.images[1])


def render_ours(rt: Runtime, scene, spp: int, seed: int = 0) -> Render:
    depth = scene.max_depth if scene.max_depth is not None else DEFAULT_MAX_DEPTH
    images, seconds = [], 0.0
    from ..integrators.device_scene import DeviceScene
    dscene = DeviceScene(rt, scene)
    for k in range(2):
        pt = PathTracer(rt, scene, seed=seed + k, max_depth=depth, device_scene=dscene,
                        spp_per_pass=min(spp, 16))
        r = pt.run(spp=spp)
        images.append(r.layers["beauty"].astype(np.float64))
        seconds = r.seconds
    return Render(images, seconds, spp, f"pyclrender ({rt.name})")


def mitsuba_sensor(camera, spp: int):
    """A Mitsuba perspective sensor of *our* camera, box filter, independent sampler."""
    import mitsuba as mi

    return mi.load_dict({
        "type": "perspective", "fov": camera.fov, "fov_axis": "y",
        "to_world": mi.ScalarTransform4f().look_at(origin=list(camera.eye),
                                                   target=list(camera.target),
                                                   up=list(camera.up)),
        "film": {"type": "hdrfilm", "width": camera.width, "height": camera.height,
                 "rfilter": {"type": "box"}, "pixel_format": "rgb"},
        "sampler": {"type": "independent", "sample_count": spp}})


def render_mitsuba(path, params: dict, camera, spp: int, seed: int = 0) -> Render:
    """Mitsuba's two renders of scene file ``path`` through ``camera`` (ours, box filter)."""
    ok, variant = mitsuba_status()
    if not ok:
        raise RuntimeError(variant)
    import mitsuba as mi

    scene = mi.load_file(str(path), **{k: str(v) for k, v in params.items()})
    sensor = mitsuba_sensor(camera, spp)
    images, seconds = [], 0.0
    for k in range(2):
        t0 = time.perf_counter()
        img = np.array(mi.render(scene, sensor=sensor, spp=spp, seed=seed + 1000 + k),
                       dtype=np.float64)
        seconds = time.perf_counter() - t0
        images.append(img[..., :3])
    return Render(images, seconds, spp, f"Mitsuba {mi.__version__} {variant}")


def block_means(lum: np.ndarray, b: int = 8) -> np.ndarray:
    h, w = (lum.shape[0] // b) * b, (lum.shape[1] // b) * b
    if h == 0 or w == 0:
        return lum.reshape(1, -1).mean(axis=1)
    return lum[:h, :w].reshape(h // b, b, w // b, b).mean(axis=(1, 3)).reshape(-1)


def compare_renders(ours: Render, ref: Render, mask: Optional[np.ndarray] = None) -> dict:
    """The figures of the module docstring for two pairs of renders of one image."""
    lo, lr = ours.mean @ LUMA, ref.mean @ LUMA
    if mask is None:
        mask = np.ones(lo.shape, bool)
    mean_o, mean_r = float(lo[mask].mean()), float(lr[mask].mean())
    eps = 1e-3 * max(mean_r, 1e-12)
    bo, br = block_means(np.where(mask, lo, 0.0)), block_means(np.where(mask, lr, 0.0))
    keep = block_means(mask.astype(float)) > 0.99
    blocks = np.abs(bo - br)[keep] / (br[keep] + eps) if keep.any() else np.zeros(1)
    quiet = mask & (lr <= np.quantile(lr[mask], 0.99))
    no = (ours.images[0] - ours.images[1]) @ LUMA
    nr = (ref.images[0] - ref.images[1]) @ LUMA
    noise_o = float(np.sqrt(np.mean(no[quiet] ** 2) / 2))
    noise_r = float(np.sqrt(np.mean(nr[quiet] ** 2) / 2))
    q_o, q_r = float(lo[quiet].mean()), float(lr[quiet].mean())
    return {"mean_ours": mean_o, "mean_mitsuba": mean_r,
            "mean_rel_diff": abs(mean_o - mean_r) / max(mean_r, 1e-12),
            "mean_rel_diff_quiet": abs(q_o - q_r) / max(q_r, 1e-12),
            "p95_block": float(np.quantile(blocks, 0.95)),
            "noise_ours": noise_o, "noise_mitsuba": noise_r,
            "noise_ratio": noise_o / noise_r if noise_r > 0 else float("inf"),
            "seconds_ours": ours.seconds, "seconds_mitsuba": ref.seconds,
            "samples_per_s_ours": ours.mean.shape[0] * ours.mean.shape[1] * ours.spp
            / max(ours.seconds, 1e-12),
            "samples_per_s_mitsuba": ref.mean.shape[0] * ref.mean.shape[1] * ref.spp
            / max(ref.seconds, 1e-12),
            "spp": ours.spp, "width": int(lo.shape[1]), "height": int(lo.shape[0]),
            "ours": ours.label, "mitsuba": ref.label}


def crop_mask(shape: tuple, crop: Optional[tuple]) -> Optional[np.ndarray]:
    """Pixels (H, W) inside ``crop`` = (x0, y0, x1, y1), half-open, or None for all."""
    if crop is None:
        return None
    x0, y0, x1, y1 = crop
    if not (0 <= x0 < x1 <= shape[1] and 0 <= y0 < y1 <= shape[0]):
        raise ValueError(f"crop {crop} does not lie inside the {shape[1]}x{shape[0]} image")
    mask = np.zeros(shape, bool)
    mask[y0:y1, x0:x1] = True
    return mask


def compare_scene(rt: Runtime, path, params: Optional[dict] = None, spp: int = 64,
                  width: Optional[int] = None, height: Optional[int] = None,
                  seed: int = 0, crop: Optional[tuple] = None) -> tuple:
    """(figures, our Render, Mitsuba's Render) for the scene file ``path``; ``crop`` limits the
    figures to a pixel box (x0, y0, x1, y1), e.g. the glossy plates of Veach's scene."""
    params = dict(params or {})
    scene = load_scene(path, **params)
    if width or height:
        cam = scene.camera
        w = width or max(1, round(height * cam.aspect))
        h = height or max(1, round(width / cam.aspect))
        scene = scene.with_resolution(w, h)
    mask = crop_mask((scene.camera.height, scene.camera.width), crop)
    ref = render_mitsuba(Path(path), params, scene.camera, spp, seed)
    ours = render_ours(rt, scene, spp, seed)
    return compare_renders(ours, ref, mask), ours, ref


def write_figures(out_stem, ours: Render, ref: Render, exposure: float = 0.0) -> tuple:
    """Side-by-side PNG (ours | Mitsuba) and a difference image (red: ours brighter)."""
    from ..imageio import write_png

    out_stem = Path(out_stem)
    gap = np.ones((ours.mean.shape[0], 4, 3))
    side = out_stem.with_name(out_stem.name + "-side-by-side.png")
    write_png(side, np.concatenate([ours.mean, gap, ref.mean], axis=1), exposure=exposure)
    lo, lr = ours.mean @ LUMA, ref.mean @ LUMA
    rel = (lo - lr) / (lr + 1e-3 * max(float(lr.mean()), 1e-12))
    t = np.clip(np.abs(rel) / 0.25, 0, 1)   # full colour at 25 % difference
    diff_img = np.stack([np.where(rel > 0, t, 0), np.zeros_like(t), np.where(rel < 0, t, 0)], -1)
    diff = out_stem.with_name(out_stem.name + "-difference.png")
    write_png(diff, diff_img)
    return side, diff
