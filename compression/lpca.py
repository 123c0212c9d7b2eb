"""The LPCA estimator (Kambhatla and Leen 1997) with SortCluster classification and SortMeans++.

A scikit-learn estimator (``BaseEstimator`` with ``ClusterMixin`` and ``TransformerMixin``) that
passes ``sklearn.utils.estimator_checks`` but for the departures it declares
(:data:`EXPECTED_FAILED_CHECKS`): ``__init__`` only stores its keyword arguments; ``fit``
validates them and the data and returns ``self``; fitted attributes end in ``_``; ``predict``,
``transform`` and ``score`` raise scikit-learn's ``NotFittedError`` before ``fit``.
"""
from __future__ import annotations

import numbers
from typing import Optional

import numpy as np

from sklearn.base import BaseEstimator, ClusterMixin, TransformerMixin
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted, validate_data

from ..device import Runtime, get_runtime
from .classify import STRATEGIES, classify_brute
from .iterate import lpca_iterations
from .objective import normalisers, normalised, objective_raw
from .seeding import INITS, READINGS

__all__ = ["LPCA", "NotFittedError", "check_array", "assign", "EXPECTED_FAILED_CHECKS"]

# scikit-learn's common checks that LPCA fails on purpose, name -> reason, for
# ``parametrize_with_checks(..., expected_failed_checks=...)``. None today: every check of
# scikit-learn 1.9 passes. (``inverse_transform(labels, coefficients)`` takes the compressed form
# rather than transform's output alone; no common check calls it.)
EXPECTED_FAILED_CHECKS: dict = {}


def check_array(X, name: str = "X", n_features: Optional[int] = None) -> np.ndarray:
    """X as a finite float64 (n, D) array, or a ValueError that names what is wrong."""
    try:
        A = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array: {exc}") from None
    if A.ndim != 2:
        raise ValueError(f"{name} must be 2-D (n_samples, n_features), got shape {A.shape}")
    if A.shape[0] == 0 or A.shape[1] == 0:
        raise ValueError(f"{name} is empty: shape {A.shape}")
    bad = ~np.isfinite(A)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(f"{name} contains NaN or infinity ({np.count_nonzero(bad)} values; "
                         f"first at row {r}, column {c}: {A[r, c]})")
    if n_features is not None and A.shape[1] != n_features:
        raise ValueError(f"{name} has {A.shape[1]} features, the model was fitted with "
                         f"{n_features}")
    return np.ascontiguousarray(A)


def assign(X: np.ndarray, means: np.ndarray, components: np.ndarray) -> np.ndarray:
    """Index of the nearest affine subspace of every row of validated X (brute force; ties to the
    lowest index): the labels of a fitted model, which ``fit`` assigns once more after the last
    subspace update so that ``labels_`` equal ``predict`` on the training data."""
    x_sq = np.einsum("ij,ij->i", X, X)
    return classify_brute(X, x_sq, means, components)[0]


class LPCA(ClusterMixin, TransformerMixin, BaseEstimator):
    """Local PCA: k affine subspaces of dimension n minimising the sum of squared distances.

    Parameters
    ----------
    n_clusters : int, default=8
    n_components : int, default=1
        Dimension of each subspace; must be below n_features. Clusters with fewer than
        n_components + 1 vectors get fewer directions (``n_components_``); missing rows of
        ``components_`` are zero.
    init : {"sortmeans++", "kmeans++", "random"}, default="sortmeans++"
    classify : {"sortcluster", "brute"}, default="sortcluster"
        Both give identical labels; SortCluster skips distance computations by bounds.
    max_iter : int, default=100
    tol : float, default=1e-6
        Stop when the relative fall of the objective is at most ``tol`` (or labels are stable).
    random_state : int, numpy Generator or None, default=None
    device : None, pyclrender.device.Runtime or str, default=None
        Where SortCluster's bound tests run: None = numpy, else an OpenCL device (a spec string
        is resolved by ``pyclrender.device.get_runtime``).
    sortmeans_reading : {"R2", "R1"}, default="R2"
        R1 = exact k-means++ accelerated by the triangle inequality (the same seeds as
        "kmeans++"); R2 = k-means++ seeds refined by sort-means k-means. R2 is the default:
        over 5 seeds on the synthetic benchmark (N=20000, k=32) its mean final phi_var was
        0.08050 against R1's 0.08090 at D=256, n=8 (lower minimum and maximum too) and equal
        (0.07438 both) at D=64, n=6, in fewer LPCA iterations; its seeding costs more time.

    Attributes
    ----------
    labels_ : ndarray (N,)
        The nearest subspace of the fitted model for every training row (a last assignment after
        the last subspace update, as scikit-learn's KMeans does): ``predict(X) == labels_``.
    means_ : ndarray (k, D)
    components_ : ndarray (k, n, D), orthonormal rows then zero rows
    n_components_ : ndarray (k,), directions used per cluster
    objective_history_ : list of float, phi_raw after every iteration (index 0: initial PCA; the
        last assignment adds one entry when it moves any label)
    objective_ : dict, final phi_raw, phi_energy (/ sum |x|^2), phi_var (/ sum |x - xbar|^2)
    n_iter_ : int, classification rounds run
    n_distances_computed_, n_distances_skipped_ : int, totals over all classifications
    skipped_fraction_ : float
    iteration_stats_ : list of dict per iteration (phi_raw, computed, skipped, n_changed,
        classify_s, pca_s)
    converged_ : bool

    Examples
    --------
    >>> from pyclrender.compression import LPCA, make_subspace_data
    >>> X, _ = make_subspace_data(600, 12, 3, 2, noise=0.01, random_state=0)
    >>> model = LPCA(n_clusters=3, n_components=2, random_state=0).fit(X)
    >>> model.components_.shape
    (3, 2, 12)
    """

    def __init__(self, n_clusters: int = 8, n_components: int = 1, *, init: str = "sortmeans++",
                 classify: str = "sortcluster", max_iter: int = 100, tol: float = 1e-6,
                 random_state=None, device=None, sortmeans_reading: str = "R2"):
        self.n_clusters = n_clusters
        self.n_components = n_components
        self.init = init
        self.classify = classify
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state
        self.device = device
        self.sortmeans_reading = sortmeans_reading

    def _check_params(self, n_samples: int, n_features: int) -> None:
        def integer(name, lo):
            v = getattr(self, name)
            if not isinstance(v, numbers.Integral) or isinstance(v, bool) or v < lo:
                raise ValueError(f"{name}={v!r}: expected an integer >= {lo}")
        integer("n_clusters", 1)
        integer("n_components", 1)
        integer("max_iter", 1)
        if self.n_clusters > n_samples:
            raise ValueError(f"n_clusters={self.n_clusters} exceeds the number of vectors "
                             f"n_samples={n_samples}")
        if self.n_components >= n_features:
            raise ValueError(f"n_components={self.n_components} must be below n_features="
                             f"{n_features}: a subspace of full dimension fits everything with "
                             "zero error and makes every cluster a tie")
        if not isinstance(self.tol, numbers.Real) or not self.tol >= 0:
            raise ValueError(f"tol={self.tol!r}: expected a real number >= 0")
        if self.init not in INITS:
            raise ValueError(f"init={self.init!r}: expected one of {list(INITS)}")
        if self.classify not in STRATEGIES:
            raise ValueError(f"classify={self.classify!r}: expected one of {sorted(STRATEGIES)}")
        if self.sortmeans_reading not in READINGS:
            raise ValueError(f"sortmeans_reading={self.sortmeans_reading!r}: expected one of "
                             f"{list(READINGS)}")

    def _runtime(self) -> Optional[Runtime]:
        if self.device is None or isinstance(self.device, Runtime):
            return self.device
        if isinstance(self.device, str):
            return get_runtime(self.device)
        raise ValueError(f"device={self.device!r}: expected None, a Runtime or a device spec")

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.non_deterministic = False      # random_state fixes every result
        return tags

    def _validate(self, X, reset: bool) -> np.ndarray:
        """scikit-learn's input checks (2-D, numeric, not sparse or complex, n_features_in_),
        then ours, which name the first NaN or infinity."""
        X = validate_data(self, X, reset=reset, dtype=np.float64, ensure_all_finite=False)
        return check_array(X)

    # -- fitting ------------------------------------------------------------------------------
    def fit(self, X, y=None) -> "LPCA":
        """Fit the subspaces to X of shape (n_samples, n_features); returns self."""
        X = self._validate(X, reset=True)
        self._check_params(*X.shape)
        rt = self._runtime() if self.classify != "brute" else None
        rng = np.random.default_rng(self.random_state)
        history, stats_rows = [], []
        computed = skipped = 0
        state = None
        for state in lpca_iterations(X, self.n_clusters, self.n_components, self.init,
                                     self.classify, self.max_iter, self.tol, rng, rt,
                                     self.sortmeans_reading):
            row = {"phi_raw": state.phi_raw, "n_changed": state.n_changed,
                   "n_reseeded": state.n_reseeded, "classify_s": state.classify_s,
                   "pca_s": state.pca_s, "computed": 0, "skipped": 0}
            if state.stats is not None:
                row.update(computed=state.stats.computed, skipped=state.stats.skipped)
                computed += state.stats.computed
                skipped += state.stats.skipped
            if state.iteration == 0 or state.n_changed:      # a no-change round repeats phi
                history.append(state.phi_raw)
            stats_rows.append(row)
        labels = assign(X, state.means, state.components)
        phi = state.phi_raw
        if np.any(labels != state.labels):    # the last subspace update moved some rows' nearest
            phi = objective_raw(X, labels, state.means, state.components)
            history.append(phi)
        self.labels_ = labels
        self.means_ = state.means
        self.components_ = state.components
        self.n_components_ = state.n_components
        self.objective_history_ = history
        self.objective_ = normalised(phi, normalisers(X))
        self.n_iter_ = state.iteration
        self.converged_ = bool(state.converged)
        self.n_distances_computed_ = computed
        self.n_distances_skipped_ = skipped
        total = computed + skipped
        self.skipped_fraction_ = skipped / total if total else 0.0
        self.iteration_stats_ = stats_rows
        return self

    def fit_predict(self, X, y=None) -> np.ndarray:
        return self.fit(X).labels_

    # -- using a fitted model -----------------------------------------------------------------
    def _check_fitted(self) -> None:
        check_is_fitted(self, ("means_", "components_"))

    def predict(self, X) -> np.ndarray:
        """Index of the nearest subspace of every row (brute force; ties to the lowest index)."""
        self._check_fitted()
        return assign(self._validate(X, reset=False), self.means_, self.components_)

    def transform(self, X) -> np.ndarray:
        """Coefficients (N, n_components) of every row in its nearest subspace (zero beyond a
        cluster's ``n_components_``); with ``predict(X)`` the compressed form of X, which
        :meth:`inverse_transform` reconstructs."""
        self._check_fitted()
        X = self._validate(X, reset=False)
        labels = assign(X, self.means_, self.components_)
        return self._coefficients(X, labels)

    def _coefficients(self, X: np.ndarray, labels: np.ndarray) -> np.ndarray:
        return np.einsum("nld,nd->nl", self.components_[labels], X - self.means_[labels])

    def inverse_transform(self, labels, coefficients) -> np.ndarray:
        """Vectors reconstructed from cluster ids and coefficients: mu_l + U_l^T c."""
        self._check_fitted()
        labels = np.asarray(labels)
        coefficients = np.asarray(coefficients, dtype=np.float64)
        k, m, _ = self.components_.shape
        if labels.ndim != 1 or labels.size and (labels.min() < 0 or labels.max() >= k):
            raise ValueError(f"labels must be a 1-D array of cluster ids in 0..{k - 1}")
        if coefficients.shape != (len(labels), m):
            raise ValueError(f"coefficients must have shape ({len(labels)}, {m}), got "
                             f"{coefficients.shape}")
        return self.means_[labels] + np.einsum("nl,nld->nd", coefficients,
                                               self.components_[labels])

    def score(self, X, y=None) -> float:
        """Minus phi_raw of X under the fitted model (higher is better, as scikit-learn's)."""
        self._check_fitted()
        X = self._validate(X, reset=False)
        return -objective_raw(X, assign(X, self.means_, self.components_), self.means_,
                              self.components_)
