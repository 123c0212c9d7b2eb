"""The measurements behind ``pyclrender bench lpca``: rows of lpca.csv and seeding.csv.

Any data set enters as an (N, D) array and a name, so transfer matrices loaded from a .prt folder
can be passed in the same way as the synthetic set. Each lpca.csv row runs brute force and SortCluster
from the same seed in lockstep, checks after every iteration that labels and objective are
identical (a benchmark of a wrong answer would be worthless), and reports both classification
times.
``phi`` is the variance-normalised objective phi_raw / sum |x - xbar|^2 (objective.py says why).
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Iterable, Optional

import numpy as np

from ..device import Runtime
from .iterate import lpca_iterations
from .lpca import LPCA, check_array
from .objective import normalisers
from .synthetic import make_subspace_data

LPCA_COLUMNS = ("dataset", "vectors", "dim", "k", "n", "init", "brute_s", "sortcluster_s",
                "speedup", "skipped_fraction", "pca_s", "iterations", "phi", "fit_s")
SEEDING_COLUMNS = ("dataset", "init", "seed", "phi", "iterations", "seconds")
# init names as written in the tables; sortmeans++ appears once per reading.
SEEDINGS = {"random": ("random", "R2"), "kmeans++": ("kmeans++", "R2"),
            "sortmeans++R1": ("sortmeans++", "R1"), "sortmeans++R2": ("sortmeans++", "R2")}


def synthetic_dataset(n_samples: int = 20000, n_features: int = 128, n_clusters: int = 32,
                      n_components: int = 6, random_state: int = 0) -> tuple:
    """(X, name) of the benchmark's synthetic set: overlapping subspaces, so LPCA must iterate."""
    X, _ = make_subspace_data(n_samples, n_features, n_clusters, n_components, noise=0.3,
                              spread=1.0, random_state=random_state)
    return X, f"synthetic-{n_samples}x{n_features}-k{n_clusters}-n{n_components}"


def compare_strategies(X: np.ndarray, n_clusters: int, n_components: int, init: str,
                       reading: str, seed: int, rt: Optional[Runtime] = None,
                       max_iter: int = 100, tol: float = 1e-6) -> dict:
    """Brute force and SortCluster run in lockstep from the same seed, so each iteration's two
    classifications are timed back to back (under the same machine load) and checked equal."""
    # Both runs get rt: brute force's classification ignores it, and the seeding (the same
    # exact procedure in both, sort_means's Lloyd steps on the device) then costs the same.
    runs = [lpca_iterations(X, n_clusters, n_components, init, strategy, max_iter, tol,
                            np.random.default_rng(seed), rt, reading)
            for strategy in ("brute", "sortcluster")]
    out = {"brute_s": 0.0, "sortcluster_s": 0.0, "pca_s": 0.0, "computed": 0, "skipped": 0,
           "classifications": 0, "fit_s": 0.0}
    # fit_s: the SortCluster run's own time (seeding, classification, PCA, objective), taken
    # between its steps so brute force's share of the lockstep is not counted.
    fit = 0.0
    brute_run, sc_run = runs
    while True:
        try:
            b = next(brute_run)
        except StopIteration:
            break
        t0 = time.perf_counter()
        s = next(sc_run)
        fit += time.perf_counter() - t0
        if not (np.array_equal(b.labels, s.labels) and b.phi_raw == s.phi_raw):
            raise RuntimeError(f"iteration {b.iteration}: SortCluster differs from brute force")
        out["pca_s"] += b.pca_s
        if b.stats is not None:
            out["brute_s"] += b.classify_s
            out["sortcluster_s"] += s.classify_s
            out["computed"] += s.stats.computed
            out["skipped"] += s.stats.skipped
            out["classifications"] += 1
        last = b
    t0 = time.perf_counter()
    next(sc_run, None)                                     # let the SortCluster run finish
    fit += time.perf_counter() - t0
    out.update(iterations=last.iteration, phi_raw=last.phi_raw, fit_s=fit)
    return out


def lpca_rows(X, name: str, n_clusters: int, n_components: int,
              inits: Iterable[str] = ("random", "sortmeans++R2"), seed: int = 0,
              rt: Optional[Runtime] = None, max_iter: int = 100, tol: float = 1e-6) -> list:
    """lpca.csv rows: brute versus SortCluster (bounds on ``rt``, or numpy when None).

    brute_s and sortcluster_s are the total classification seconds of the fit; pca_s the total
    of the per-cluster PCA updates (the same in both); fit_s the whole SortCluster fit (seeding
    included) to convergence or ``max_iter``.
    """
    X = check_array(X)
    var = normalisers(X)["variance"]
    rows = []
    for label in inits:
        init, reading = SEEDINGS[label]
        c = compare_strategies(X, n_clusters, n_components, init, reading, seed, rt, max_iter,
                               tol)
        b_s, f_s = c["brute_s"], c["sortcluster_s"]
        total = c["computed"] + c["skipped"]
        rows.append({"dataset": name, "vectors": X.shape[0], "dim": X.shape[1],
                     "k": n_clusters, "n": n_components, "init": label,
                     "brute_s": round(b_s, 6), "sortcluster_s": round(f_s, 6),
                     "speedup": float(f"{b_s / f_s:.4g}") if f_s > 0 else float("nan"),
                     "skipped_fraction": round(c["skipped"] / total, 4) if total else 0.0,
                     "pca_s": round(c["pca_s"], 6), "iterations": c["iterations"],
                     "phi": c["phi_raw"] / var if var > 0 else 0.0,
                     "fit_s": round(c["fit_s"], 3)})
    return rows


def seeding_rows(X, name: str, n_clusters: int, n_components: int,
                 inits: Iterable[str] = tuple(SEEDINGS), seeds: Iterable[int] = range(5),
                 rt: Optional[Runtime] = None, max_iter: int = 100, tol: float = 1e-6) -> list:
    """seeding.csv rows: final phi, iterations and seconds of a whole fit per init and seed."""
    X = check_array(X)
    rows = []
    for label in inits:
        init, reading = SEEDINGS[label]
        for seed in seeds:
            t0 = time.perf_counter()
            model = LPCA(n_clusters, n_components, init=init, sortmeans_reading=reading,
                         classify="sortcluster", device=rt, max_iter=max_iter, tol=tol,
                         random_state=seed).fit(X)
            rows.append({"dataset": name, "init": label, "seed": seed,
                         "phi": model.objective_["phi_var"], "iterations": model.n_iter_,
                         "seconds": round(time.perf_counter() - t0, 4)})
    return rows


def write_csv(rows: list, path, columns: Iterable[str]) -> Path:
    """Write rows atomically (temporary file in the same folder, then rename)."""
    from ..benchmarks.csvout import write_csv as write_table

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_table(path, rows, columns)
    return path


def summarise_seeding(rows: list) -> dict:
    """Mean, min and max final phi per init over the seeds."""
    out = {}
    for label in dict.fromkeys(r["init"] for r in rows):
        phis = np.array([r["phi"] for r in rows if r["init"] == label])
        out[label] = {"mean": float(phis.mean()), "min": float(phis.min()),
                      "max": float(phis.max()), "seeds": len(phis)}
    return out
