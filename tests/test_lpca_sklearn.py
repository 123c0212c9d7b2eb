"""LPCA under scikit-learn's own estimator checks, and the fitted model's own labels."""
import numpy as np
import pytest
from sklearn.base import clone
from sklearn.utils.estimator_checks import parametrize_with_checks

from pyclrender.compression import LPCA, make_subspace_data
from pyclrender.compression.lpca import EXPECTED_FAILED_CHECKS


@parametrize_with_checks([LPCA(random_state=0, classify="brute"), LPCA(random_state=0)],
                         expected_failed_checks=lambda est: EXPECTED_FAILED_CHECKS)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


@pytest.mark.parametrize("data", ["structured", "structureless"])
@pytest.mark.parametrize("classify", ["brute", "sortcluster"])
def test_labels_are_the_fitted_models_nearest_subspaces(data, classify, rng):
    if data == "structured":
        X, _ = make_subspace_data(800, 10, 4, 2, noise=0.2, spread=0.8, random_state=1)
    else:  # no subspaces to find: the case where labels used to lag the last subspace update
        X = rng.normal(size=(2000, 8))
    model = LPCA(6, 2, classify=classify, init="random", max_iter=5, random_state=0).fit(X)
    np.testing.assert_array_equal(model.predict(X), model.labels_)
    # independently of the code under test: distances by numpy's least squares
    d = np.empty((len(X), 6))
    for j in range(6):
        B = model.components_[j][np.any(model.components_[j] != 0, axis=1)].T
        R = X - model.means_[j]
        if B.size:
            R = R - (B @ np.linalg.lstsq(B, R.T, rcond=None)[0]).T
        d[:, j] = np.linalg.norm(R, axis=1)
    best = d[np.arange(len(X)), model.labels_]
    assert np.all(best <= d.min(axis=1) * (1 + 1e-9) + 1e-12)
    assert model.objective_["phi_raw"] == pytest.approx(np.sum(best ** 2), rel=1e-9)


def test_transform_is_the_coefficients_in_the_assigned_subspace():
    X, _ = make_subspace_data(600, 12, 3, 2, noise=0.01, random_state=5)
    model = LPCA(3, 2, random_state=1).fit(X)
    coefs = model.transform(X)
    assert isinstance(coefs, np.ndarray) and coefs.shape == (600, 2)
    np.testing.assert_allclose(model.fit_transform(X), coefs)
    labels = model.predict(X)
    X_hat = model.inverse_transform(labels, coefs)
    assert np.sum((X - X_hat) ** 2) == pytest.approx(model.objective_["phi_raw"], rel=1e-9)
    again = clone(model).fit(X)
    np.testing.assert_array_equal(again.labels_, model.labels_)


def test_clone_shares_the_device_runtime(rt):
    model = LPCA(3, 1, device=rt)
    assert clone(model).device is rt
    X, _ = make_subspace_data(60 if rt.oclgrind else 300, 6, 3, 1, random_state=2)
    a, b = clone(model).set_params(random_state=0).fit(X), LPCA(3, 1, random_state=0).fit(X)
    np.testing.assert_array_equal(a.labels_, b.labels_)   # on the device as in numpy

