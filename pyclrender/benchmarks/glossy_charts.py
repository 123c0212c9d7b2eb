"""Charts of ``bench glossy``: error against time (log-log, one curve per method) and crops of the
methods side by side at equal time with the reference. matplotlib with the Agg backend (no
display), written atomically."""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..imageio import atomic_path, tonemap_srgb

_LUMA = np.array([0.2126, 0.7152, 0.0722])


def _pyplot():
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def glossiest_window(reference: np.ndarray, size: int) -> tuple:
    """(y0, y1, x0, x1) of the ``size`` x ``size`` window (clipped to the image) holding the most
    glossy-term luminance of ``reference`` (H, W, 3): where the term matters most to the image.
    A summed-area table scores every placement; ties go to the first in row-major order."""
    h, w = reference.shape[:2]
    sh, sw = min(size, h), min(size, w)
    lum = np.nan_to_num(np.asarray(reference, np.float64) @ _LUMA)
    sat = np.zeros((h + 1, w + 1))
    sat[1:, 1:] = lum.cumsum(0).cumsum(1)
    score = sat[sh:, sw:] - sat[:-sh, sw:] - sat[sh:, :-sw] + sat[:-sh, :-sw]
    y0, x0 = np.unravel_index(int(np.argmax(score)), score.shape)
    return int(y0), int(y0 + sh), int(x0), int(x0 + sw)


def exposure_for(image: np.ndarray, percentile: float = 99.0) -> float:
    """Stops that map the ``percentile`` of the luminance to 0.8 (no exposure for a black image)."""
    lum = np.nan_to_num(np.asarray(image, np.float64) @ _LUMA)
    top = float(np.percentile(lum, percentile)) if lum.size else 0.0
    return float(np.log2(0.8 / top)) if top > 0 else 0.0


def plot_error_vs_time(path, rows: Sequence[Mapping], title: str) -> None:
    """relMSE of the glossy term and of the beauty against time, log-log, a curve per method."""
    plt = _pyplot()
    from matplotlib.ticker import FuncFormatter, NullFormatter
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for ax, col, label in ((axes[0], "relmse_glossy", "relative MSE, glossy term"),
                           (axes[1], "relmse_beauty", "relative MSE, beauty")):
        for m in methods:
            pts = sorted((r["time_s"], r[col]) for r in rows if r["method"] == m
                         and r["time_s"] > 0 and np.isfinite(r[col]) and r[col] > 0)
            if pts:
                t, e = zip(*pts)
                ax.loglog(t, e, marker="o", label=m)
        ax.set_xticks(sorted({r["budget_s"] for r in rows}))   # ticks at the budgets
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("time (s); ticks at the budgets")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_lines():
            ax.legend()
        else:  # every error at or below the reference's noise floor: nothing to draw on log axes
            ax.text(0.5, 0.5, "no error above the reference's noise to plot",
                    transform=ax.transAxes, ha="center", va="center")
    fig.suptitle(title)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def plot_crops(path, reference: np.ndarray, images: Mapping[tuple, np.ndarray],
               errors: Mapping[tuple, float], methods: Sequence[str], budgets: Sequence[float],
               window: tuple, title: str) -> None:
    """A grid: one row per budget, the reference then each method's glossy term in ``window``
    (y0, y1, x0, x1), all at the reference's exposure; ``images`` and ``errors`` are keyed by
    (method, budget), the error printed over each crop."""
    plt = _pyplot()
    y0, y1, x0, x1 = window
    crop = lambda img: np.asarray(img)[y0:y1, x0:x1]
    ref = crop(reference)
    stops = exposure_for(ref)
    cols = 1 + len(methods)
    rows = max(1, len(budgets))
    fig, axes = plt.subplots(rows, cols, figsize=(2.2 * cols, 2.3 * rows + 0.4), squeeze=False,
                             constrained_layout=True)
    for i, b in enumerate(budgets):
        axes[i, 0].imshow(tonemap_srgb(ref, stops), interpolation="nearest")
        axes[i, 0].set_title("reference", fontsize=8)
        axes[i, 0].set_ylabel(f"{b:g} s", fontsize=9)
        for j, m in enumerate(methods, start=1):
            img = images.get((m, b))
            ax = axes[i, j]
            if img is not None:
                ax.imshow(tonemap_srgb(crop(img), stops), interpolation="nearest")
                ax.set_title(f"{m}  relMSE {errors.get((m, b), float('nan')):.3g}", fontsize=8)
            else:
                ax.set_title(f"{m}: not run", fontsize=8)
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title, fontsize=10)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
