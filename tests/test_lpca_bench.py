"""Benchmark rows for lpca.csv / seeding.csv, the synthetic data set, the objective's normalisers."""
import csv

import numpy as np
import pytest

from pyclrender.compression.bench import (LPCA_COLUMNS, SEEDING_COLUMNS, lpca_rows, seeding_rows,
                                          summarise_seeding, synthetic_dataset, write_csv)
from pyclrender.compression.objective import normalised, normalisers
from pyclrender.compression.synthetic import make_subspace_data


def test_lpca_rows_have_the_issue_columns_and_consistent_figures():
    X, name = synthetic_dataset(1500, 24, 6, 3)
    rows = lpca_rows(X, name, 6, 3, inits=("random", "sortmeans++R2"))
    assert [tuple(r) for r in rows] == [LPCA_COLUMNS] * 2
    for r in rows:
        assert (r["vectors"], r["dim"], r["k"], r["n"]) == (1500, 24, 6, 3)
        assert r["brute_s"] > 0 and r["sortcluster_s"] > 0 and r["iterations"] >= 1
        assert r["speedup"] == pytest.approx(r["brute_s"] / r["sortcluster_s"], rel=2e-3)
        assert 0.0 < r["skipped_fraction"] < 1.0
        assert 0.0 < r["phi"] < 1.0


def test_seeding_rows_and_summary():
    X, name = synthetic_dataset(800, 12, 4, 2)
    rows = seeding_rows(X, name, 4, 2, inits=("random", "sortmeans++R1"), seeds=(0, 1))
    assert [tuple(r) for r in rows] == [SEEDING_COLUMNS] * 4
    summary = summarise_seeding(rows)
    assert set(summary) == {"random", "sortmeans++R1"}
    phis = [r["phi"] for r in rows if r["init"] == "random"]
    assert summary["random"]["mean"] == pytest.approx(np.mean(phis))


def test_write_csv_round_trip_and_atomicity(tmp_path):
    rows = [{"dataset": "a", "init": "random", "seed": 0, "phi": 0.5, "iterations": 3,
             "seconds": 1.0}]
    path = write_csv(rows, tmp_path / "out" / "seeding.csv", SEEDING_COLUMNS)
    with open(path) as f:
        back = list(csv.DictReader(f))
    assert back[0]["phi"] == "0.5" and list(back[0]) == list(SEEDING_COLUMNS)
    with pytest.raises(ValueError):
        write_csv([{"bogus": 1}], path, SEEDING_COLUMNS)
    with open(path) as f:                              # the old file is intact, no temp left
        assert list(csv.DictReader(f))[0]["phi"] == "0.5"
    assert [p.name for p in path.parent.iterdir()] == ["seeding.csv"]


def test_synthetic_data_has_the_structure_it_claims():
    X, truth = make_subspace_data(4000, 10, 3, 2, noise=0.05, random_state=0)
    r = X - truth["means"][truth["labels"]]
    B = truth["bases"][truth["labels"]]
    resid = r - np.einsum("nl,nld->nd", np.einsum("nld,nd->nl", B, r), B)
    # Off the true subspaces only the noise is left: D - n = 8 dimensions of variance 0.05^2.
    assert np.mean(np.sum(resid ** 2, axis=1)) == pytest.approx(8 * 0.05 ** 2, rel=0.05)
    gram = np.einsum("kld,kmd->klm", truth["bases"], truth["bases"])
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(2), gram.shape), atol=1e-12)
    with pytest.raises(ValueError, match="n_components"):
        make_subspace_data(10, 3, 2, 4)


def test_objective_normalisations():
    X = np.array([[1.0, 2.0], [3.0, 4.0]])
    norms = normalisers(X)
    assert norms == {"energy": 30.0, "variance": 4.0}
    assert normalised(2.0, norms) == {"phi_raw": 2.0, "phi_energy": 2.0 / 30.0, "phi_var": 0.5}
    assert normalised(0.0, normalisers(np.ones((3, 2))))["phi_var"] == 0.0
