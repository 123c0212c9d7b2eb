"""LPCA: SortCluster equals brute force after every iteration; estimator contract; stability."""
import numpy as np
import pytest

from pyclrender.compression import LPCA, NotFittedError, make_subspace_data
from pyclrender.compression.iterate import lpca_iterations, reseed_empty
from pyclrender.compression.objective import objective_raw


def oracle_distance(x, mean, basis):
    """Distance to an affine subspace by least squares (numpy's lstsq, not the code under test)."""
    B = basis[np.any(basis != 0, axis=1)].T
    r = x - mean
    if B.shape[1] == 0:
        return float(np.linalg.norm(r))
    return float(np.linalg.norm(r - B @ np.linalg.lstsq(B, r, rcond=None)[0]))

DATASETS = {
    # name: (N, D, k, m, noise, spread): well separated, overlapping, nearly exact
    "separated": (1500, 24, 6, 3, 0.05, 3.0),
    "overlapping": (1500, 24, 8, 3, 0.4, 0.8),
    "exactish": (800, 16, 4, 2, 1e-7, 1.0),
}


def lockstep(X, k, m, init, seed, rt=None, fit_k=None):
    """The two strategies' states side by side, iteration by iteration."""
    runs = [lpca_iterations(X, k, m, init, s, 30, 0.0, np.random.default_rng(seed),
                            rt if s == "sortcluster" else None) for s in ("brute", "sortcluster")]
    return list(zip(*runs))


@pytest.mark.parametrize("name", sorted(DATASETS))
@pytest.mark.parametrize("seed", [0, 1])
def test_sortcluster_identical_to_brute_every_iteration(name, seed):
    N, D, k, m, noise, spread = DATASETS[name]
    X, _ = make_subspace_data(N, D, k, m, noise=noise, spread=spread, random_state=seed + 10)
    pairs = lockstep(X, k, m, "random", seed)
    assert len(pairs) >= 2
    skipped = 0
    for b, s in pairs:
        np.testing.assert_array_equal(s.labels, b.labels)
        assert s.phi_raw == b.phi_raw
        np.testing.assert_array_equal(s.components, b.components)
        if s.stats is not None:
            skipped += s.stats.skipped
            assert s.stats.computed + s.stats.skipped == N * k
    assert skipped > 0
    # The end is a fixed point of exact classification: an independent oracle agrees.
    last = pairs[-1][0]
    for r in range(0, N, 97):
        d = [oracle_distance(X[r], last.means[j], last.components[j]) for j in range(k)]
        assert d[last.labels[r]] <= min(d) * (1 + 1e-9) + 1e-12


def test_device_path_identical_to_numpy_path(rt):
    N, D, k, m = (200, 16, 8, 3) if rt.oclgrind else (2000, 32, 10, 4)
    X, _ = make_subspace_data(N, D, k, m, noise=0.3, spread=1.0, random_state=3)
    kw = dict(n_clusters=k, n_components=m, init="kmeans++", random_state=4, max_iter=6 if
              rt.oclgrind else 30, tol=0.0)
    brute = LPCA(classify="brute", **kw).fit(X)
    dev = LPCA(classify="sortcluster", device=rt, **kw).fit(X)
    np.testing.assert_array_equal(dev.labels_, brute.labels_)
    assert dev.objective_history_ == brute.objective_history_
    assert dev.n_distances_skipped_ > 0


def test_objective_falls_monotonically_and_recovers_the_structure():
    X, truth = make_subspace_data(3000, 20, 5, 3, noise=0.02, spread=2.0, random_state=2)
    model = LPCA(5, 3, random_state=0, tol=0.0).fit(X)
    h = np.array(model.objective_history_)
    assert np.all(np.diff(h) <= 1e-9 * h[:-1])
    # Best possible phi is about N (D - m) noise^2; a wrong partition is far above it.
    assert model.objective_["phi_raw"] < 1.5 * 3000 * 17 * 0.02 ** 2
    same = [np.unique(truth["labels"][model.labels_ == j]).size for j in range(5)]
    assert same == [1] * 5
    assert model.objective_["phi_raw"] == pytest.approx(objective_raw(
        X, model.labels_, model.means_, model.components_))
    gram = np.einsum("kld,kmd->klm", model.components_, model.components_)
    np.testing.assert_allclose(gram, np.broadcast_to(np.eye(3), gram.shape), atol=1e-10)


def test_transform_inverse_transform_and_score():
    X, _ = make_subspace_data(1000, 12, 3, 2, noise=0.01, random_state=5)
    model = LPCA(3, 2, random_state=1).fit(X)
    labels, coefs = model.predict(X), model.transform(X)
    np.testing.assert_array_equal(labels, model.labels_)
    X_hat = model.inverse_transform(labels, coefs)
    assert np.sum((X - X_hat) ** 2) == pytest.approx(model.objective_["phi_raw"], rel=1e-9)
    assert model.score(X) == pytest.approx(-model.objective_["phi_raw"], rel=1e-9)
    with pytest.raises(ValueError, match="coefficients"):
        model.inverse_transform(labels, coefs[:, :1])
    with pytest.raises(ValueError, match="features"):
        model.predict(X[:, :5])


def test_estimator_contract():
    model = LPCA(4, 2, init="kmeans++", random_state=3)
    params = model.get_params()
    assert params["n_clusters"] == 4 and params["init"] == "kmeans++"
    clone = LPCA(**params)
    assert clone.get_params() == params
    assert clone.set_params(tol=0.5) is clone and clone.tol == 0.5
    with pytest.raises(ValueError, match="(?i)invalid parameter"):
        clone.set_params(bogus=1)
    with pytest.raises(NotFittedError):
        model.predict(np.zeros((2, 5)))
    X, _ = make_subspace_data(300, 6, 4, 2, random_state=0)
    assert model.fit(X) is model
    again = LPCA(**params).fit(X)
    np.testing.assert_array_equal(again.labels_, model.labels_)        # random_state fixes it
    assert not hasattr(LPCA(), "labels_")                              # __init__ stores only


@pytest.mark.parametrize("bad, match", [
    (dict(n_clusters=0), "n_clusters"), (dict(n_components=6), "n_components"),
    (dict(n_clusters=31), "n_clusters"), (dict(init="best"), "init"),
    (dict(classify="fast"), "classify"), (dict(tol=-1.0), "tol"),
    (dict(sortmeans_reading="R3"), "sortmeans_reading"), (dict(max_iter=0), "max_iter"),
    (dict(device=3.5), "device")])
def test_bad_parameters_are_refused(bad, match):
    X = np.random.default_rng(0).normal(size=(30, 6))
    kw = dict(n_clusters=3, n_components=2) | bad
    with pytest.raises(ValueError, match=match):
        LPCA(**kw).fit(X)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_gives_a_clear_error(value):
    X = np.random.default_rng(0).normal(size=(40, 5))
    X[7, 2] = value
    with pytest.raises(ValueError, match="NaN or infinity.*row 7, column 2"):
        LPCA(3, 2).fit(X)


def test_k_equal_to_number_of_vectors_fits_exactly():
    X = np.random.default_rng(1).normal(size=(12, 5))
    for strategy in ("brute", "sortcluster"):
        model = LPCA(12, 2, classify=strategy, init="kmeans++", random_state=0).fit(X)
        assert sorted(model.labels_) == list(range(12))
        assert model.objective_["phi_raw"] == 0.0
        assert np.all(model.n_components_ == 0)


def test_duplicate_vectors_and_empty_clusters():
    rng = np.random.default_rng(2)
    base = rng.normal(size=(5, 6))
    X = np.repeat(base, 40, axis=0)                   # 5 distinct vectors, 40 copies each
    models = [LPCA(8, 2, classify=s, init="random", random_state=7).fit(X)
              for s in ("brute", "sortcluster")]
    np.testing.assert_array_equal(models[0].labels_, models[1].labels_)
    last = list(lpca_iterations(X, 8, 2, "random", "brute", 100, 1e-6,
                                np.random.default_rng(7), None))[-1]
    assert np.bincount(last.labels, minlength=8).min() >= 1           # re-seeding: none empty
    for model in models:
        # the last assignment sends each copy to the lowest-index nearest subspace (ties), so
        # clusters may end empty there, as in scikit-learn's KMeans; labels_ stay predict's
        np.testing.assert_array_equal(model.predict(X), model.labels_)
        assert model.objective_["phi_raw"] < 1e-20                    # 5 points, 8 clusters
        assert np.all(np.isfinite(model.components_))


def test_small_clusters_use_fewer_directions_and_stay_exact():
    rng = np.random.default_rng(3)
    big = rng.normal(size=(200, 8))
    tiny = rng.normal(size=(3, 8)) * 0.01 + 30.0      # 3 vectors: at most 2 directions
    X = np.concatenate([big, tiny])
    kw = dict(n_clusters=2, n_components=4, init="kmeans++", random_state=0)
    a = LPCA(classify="brute", **kw).fit(X)
    b = LPCA(classify="sortcluster", **kw).fit(X)
    np.testing.assert_array_equal(a.labels_, b.labels_)
    assert sorted(a.n_components_) == [2, 4]
    small = int(np.argmin(a.n_components_))
    assert np.all(a.components_[small, 2:] == 0.0)                    # padded, not invented
    assert np.sum(a.labels_ == small) == 3


def test_empty_cluster_reseed_is_deterministic():
    labels = np.array([0, 0, 0, 2, 2, 0])
    resid = np.array([1.0, 5.0, 5.0, 9.0, 0.5, 2.0])
    new, n = reseed_empty(labels, resid, 4)
    # cluster 1 takes vector 3 (largest residual, its cluster keeps vector 4); cluster 3 then
    # takes vector 1 (5.0, the lower index of the tie).
    np.testing.assert_array_equal(new, [0, 3, 0, 1, 2, 0])
    assert n == 2
