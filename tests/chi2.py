"""A chi-square goodness-of-fit harness for direction samplers, after Mitsuba 3's chi2 tests.

Samples are binned on a (theta, phi) grid around a chosen pole (the z axis, or a lobe's axis so
that a sharp lobe spans many rows); the pdf is integrated over every cell by Gauss-Legendre
quadrature in (theta, phi) with the sin(theta) Jacobian, split at angles where the pdf jumps;
cells expecting fewer than 5 samples are pooled; a sample where the pdf is 0, or in a cell that
expects none, fails outright; the p-value is compared with a significance Sidak-corrected for the
number of tests. Reusable for any sampler: give it directions and a pdf function.

    grid = SphereGrid(theta_edges=warped_theta_edges(51, warp=3), axis=lobe_axis)
    result = chi2_test(dirs, lambda w: pdf_fn(w), grid, n_tests=12)
    assert result.ok, result.report(tmp_path)   # saves the counts when it fails
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from scipy import stats

from pyclrender.core.frame import frame_numpy, to_local_numpy, to_world_numpy

PdfFn = Callable[[np.ndarray], np.ndarray]


def warped_theta_edges(n_rows: int = 51, warp: float = 1.0) -> np.ndarray:
    """Row edges theta_i = pi (i / n_rows)^warp: uniform for warp 1, finer near the pole above.
    An odd n_rows keeps the equator (a hemisphere's boundary) inside a row, not on an edge."""
    if n_rows < 1 or warp <= 0:
        raise ValueError(f"n_rows must be >= 1 and warp > 0, got {n_rows}, {warp}")
    return np.pi * (np.arange(n_rows + 1) / n_rows) ** warp


@dataclass
class SphereGrid:
    """Cells of the sphere: rows between theta_edges (0 .. pi) around ``axis``, n_phi columns.

    ``breaks``: polar angles (around the axis) where the pdf is discontinuous; quadrature splits
    cells there so that their integrals stay accurate. ``order``: Gauss points per dimension;
    ``atol``, ``max_depth``: the adaptive refinement of :meth:`cell_integrals`.
    """
    theta_edges: np.ndarray = field(default_factory=warped_theta_edges)
    n_phi: int = 101
    axis: Sequence[float] = (0.0, 0.0, 1.0)
    breaks: Sequence[float] = ()
    order: int = 5
    atol: float = 1e-8
    max_depth: int = 4

    def __post_init__(self):
        e = np.asarray(self.theta_edges, dtype=np.float64)
        if e[0] != 0.0 or not np.isclose(e[-1], np.pi) or np.any(np.diff(e) <= 0):
            raise ValueError("theta_edges must rise strictly from 0 to pi")
        self.theta_edges = e
        a = np.asarray(self.axis, dtype=np.float64)
        self.basis = frame_numpy(a / np.linalg.norm(a))

    @property
    def shape(self) -> tuple:
        return len(self.theta_edges) - 1, self.n_phi

    def direction(self, theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
        st = np.sin(theta)
        local = np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=-1)
        return to_world_numpy(self.basis, local)

    def histogram(self, dirs: np.ndarray) -> np.ndarray:
        """Counts of directions (n, 3) per cell, shape (rows, n_phi)."""
        local = to_local_numpy(self.basis, np.asarray(dirs, dtype=np.float64))
        theta = np.arccos(np.clip(local[:, 2], -1.0, 1.0))
        phi = np.mod(np.arctan2(local[:, 1], local[:, 0]), 2.0 * np.pi)
        rows, cols = self.shape
        r = np.clip(np.searchsorted(self.theta_edges, theta, side="right") - 1, 0, rows - 1)
        c = np.clip((phi * (cols / (2.0 * np.pi))).astype(np.int64), 0, cols - 1)
        return np.bincount(r * cols + c, minlength=rows * cols).reshape(rows, cols)

    def _rectangles(self) -> tuple:
        """The cells as (theta0, theta1, phi0, phi1) rectangles, rows split at the breaks;
        returns (rects (m, 4), cell index (m,))."""
        rows, cols = self.shape
        e = self.theta_edges
        pieces = []
        for r in range(rows):
            cuts = [b for b in self.breaks if e[r] < b < e[r + 1]]
            bounds = [e[r]] + sorted(cuts) + [e[r + 1]]
            pieces += [(r, t0, t1) for t0, t1 in zip(bounds[:-1], bounds[1:])]
        step = 2.0 * np.pi / cols
        rects = np.array([(t0, t1, c * step, (c + 1) * step) for r, t0, t1 in pieces
                          for c in range(cols)])
        cells = np.array([r * cols + c for r, _, _ in pieces for c in range(cols)])
        return rects, cells

    def _gauss(self, pdf: PdfFn, rects: np.ndarray, chunk: int = 20000) -> np.ndarray:
        """Tensor Gauss-Legendre integral of pdf * sin(theta) over each rectangle."""
        x, w = np.polynomial.legendre.leggauss(self.order)
        out = np.empty(len(rects))
        for i in range(0, len(rects), chunk):
            t0, t1, p0, p1 = (rects[i:i + chunk, j, None] for j in range(4))
            theta = 0.5 * (t0 + t1) + 0.5 * (t1 - t0) * x  # (m, q)
            phi = 0.5 * (p0 + p1) + 0.5 * (p1 - p0) * x
            th, ph = np.broadcast_arrays(theta[:, :, None], phi[:, None, :])
            values = np.asarray(pdf(self.direction(th, ph).reshape(-1, 3)),
                                dtype=np.float64).reshape(th.shape)
            wt = ((0.5 * (t1 - t0) * w * np.sin(theta))[:, :, None]
                  * (0.5 * (p1 - p0) * w)[:, None, :])
            out[i:i + chunk] = np.sum(values * wt, axis=(1, 2))
        return out

    def cell_integrals(self, pdf: PdfFn) -> np.ndarray:
        """Integral of the pdf over each cell (rows, n_phi), in the area element
        sin(theta) dtheta dphi. Adaptive: a rectangle whose Gauss estimate disagrees with the sum
        over its four quarters by more than ``atol`` is quartered again, up to ``max_depth``
        times (a pdf's kinks and point discontinuities, such as GGX's at wi = -wo, need it)."""
        rects, cells = self._rectangles()
        coarse = self._gauss(pdf, rects)
        total = np.zeros(self.shape[0] * self.shape[1])
        for depth in range(self.max_depth + 1):
            t0, t1, p0, p1 = rects.T
            tm, pm = 0.5 * (t0 + t1), 0.5 * (p0 + p1)
            quarters = np.stack([np.stack(q, axis=1) for q in
                                 ((t0, tm, p0, pm), (t0, tm, pm, p1), (tm, t1, p0, pm),
                                  (tm, t1, pm, p1))], axis=1)  # (m, 4, 4)
            fine_parts = self._gauss(pdf, quarters.reshape(-1, 4)).reshape(-1, 4)
            fine = fine_parts.sum(axis=1)
            done = np.abs(fine - coarse) <= self.atol
            if depth == self.max_depth:
                done[:] = True
            np.add.at(total, cells[done], fine[done])
            if np.all(done):
                break
            rects = quarters[~done].reshape(-1, 4)
            cells = np.repeat(cells[~done], 4)
            coarse = fine_parts[~done].reshape(-1)
        return total.reshape(self.shape)


def integrate_pdf(pdf: PdfFn, grid: SphereGrid) -> float:
    """The pdf integrated over the whole sphere by the grid's quadrature."""
    return float(np.sum(grid.cell_integrals(pdf)))


def sidak_threshold(significance: float, n_tests: int) -> float:
    """Per-test significance such that n_tests independent tests fail together with probability
    ``significance`` when every null hypothesis holds."""
    return 1.0 - (1.0 - significance) ** (1.0 / n_tests)


def pooled_chi2(observed: np.ndarray, expected: np.ndarray, min_expected: float = 5.0) -> tuple:
    """(statistic, degrees of freedom, p-value) with cells expecting < min_expected pooled into
    one (itself merged into the next-smallest cell if still below min_expected)."""
    o, e = np.ravel(observed).astype(np.float64), np.ravel(expected).astype(np.float64)
    order = np.argsort(e, kind="stable")
    o, e = o[order], e[order]
    n_small = int(np.searchsorted(e, min_expected))
    pool_o, pool_e = o[:n_small].sum(), e[:n_small].sum()
    o, e = o[n_small:], e[n_small:]
    if pool_e > 0 and pool_e < min_expected and len(e):
        o[0] += pool_o
        e[0] += pool_e
    elif pool_e > 0 or pool_o > 0:
        o, e = np.append(o, pool_o), np.append(e, pool_e)
    if len(e) < 2:
        raise ValueError("fewer than two cells to test: take more samples or a coarser grid")
    if np.any((e <= 0) & (o > 0)):
        return np.inf, len(e) - 1, 0.0
    statistic = float(np.sum((o - e) ** 2 / e))
    dof = len(e) - 1
    return statistic, dof, float(stats.chi2.sf(statistic, dof))


@dataclass
class Chi2Result:
    ok: bool
    p_value: float
    threshold: float
    statistic: float
    dof: int
    message: str
    observed: np.ndarray
    expected: np.ndarray

    def report(self, folder, name: str = "chi2") -> str:
        """The message, after saving the observed and expected counts per cell (the histograms
        Mitsuba dumps on failure) to ``folder/NAME.npz`` and ``folder/NAME.csv``; use it as the
        assert message, which Python builds only when the assertion fails."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        np.savez(folder / f"{name}.npz", observed=self.observed, expected=self.expected)
        rows, cols = np.indices(np.shape(self.observed))
        table = np.column_stack([rows.ravel(), cols.ravel(), np.ravel(self.observed),
                                 np.ravel(self.expected)])
        np.savetxt(folder / f"{name}.csv", table, fmt=["%d", "%d", "%d", "%.6g"], delimiter=",",
                   header="row,col,observed,expected", comments="")
        return f"{self.message}\nobserved and expected counts: {folder / name}.npz and .csv"


def _worst_cells(grid: SphereGrid, observed, expected, k: int = 5) -> str:
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(expected > 0, (observed - expected) / np.sqrt(expected),
                     np.inf * (observed > 0))
    lines = []
    for flat in np.argsort(-np.abs(np.nan_to_num(z, nan=0.0)), axis=None)[:k]:
        r, c = np.unravel_index(flat, observed.shape)
        lines.append(f"  theta [{grid.theta_edges[r]:.4f}, {grid.theta_edges[r + 1]:.4f}] "
                     f"phi cell {c}: observed {observed[r, c]}, expected {expected[r, c]:.2f}")
    return "\n".join(lines)


def chi2_test(dirs: np.ndarray, pdf: PdfFn, grid: SphereGrid, n_tests: int = 1,
              significance: float = 0.01, min_expected: float = 5.0) -> Chi2Result:
    """Goodness of fit of sampled unit directions (n, 3) to the density ``pdf`` (solid angle).

    Fails when a sample is not a unit vector, lands where the pdf is 0 (or in a cell whose
    integral is 0), or when the pooled chi-square p-value is below the Sidak-corrected threshold.
    """
    dirs = np.asarray(dirs, dtype=np.float64)
    n = len(dirs)
    threshold = sidak_threshold(significance, n_tests)
    empty = np.zeros(grid.shape)

    def fail(msg: str) -> Chi2Result:
        return Chi2Result(False, 0.0, threshold, np.inf, 0, msg, empty, empty)

    if n == 0:
        return fail("no samples")
    length = np.linalg.norm(dirs, axis=1)
    if not np.all(np.abs(length - 1.0) < 1e-3):
        return fail(f"{np.count_nonzero(~(np.abs(length - 1.0) < 1e-3))} samples are not unit")
    at_samples = np.asarray(pdf(dirs), dtype=np.float64)
    zero = ~(at_samples > 0.0)
    if np.any(zero):
        return fail(f"{np.count_nonzero(zero)} of {n} samples land where the pdf is 0, "
                    f"e.g. {dirs[np.argmax(zero)]}")
    observed = grid.histogram(dirs)
    expected = n * grid.cell_integrals(pdf)
    if np.any((expected <= 0) & (observed > 0)):
        return Chi2Result(False, 0.0, threshold, np.inf, 0, "samples in cells where the pdf "
                          "integrates to 0:\n" + _worst_cells(grid, observed, expected),
                          observed, expected)
    statistic, dof, p = pooled_chi2(observed, expected, min_expected)
    ok = p >= threshold
    msg = (f"chi2 = {statistic:.1f} on {dof} dof, p = {p:.3g} "
           f"({'>=' if ok else '<'} {threshold:.3g}); pdf integral {expected.sum() / n:.6f}")
    if not ok:
        msg += "\nmost deviating cells:\n" + _worst_cells(grid, observed, expected)
    return Chi2Result(bool(ok), p, threshold, statistic, dof, msg, observed, expected)
