"""Row reconstruction in a subspace from a few entries (pyclrender.animation.reconstruct): a planted
low-rank matrix plus noise is recovered, leverage-chosen entries beat uniform ones on a shadow
edge, and the held-out check flags rows that are not in the subspace."""
import numpy as np

from pyclrender.animation.reconstruct import (fit_rows, heldout_error, leverage,
                                              sampling_probability, systematic)
from pyclrender.animation.rows_device import choose_numpy, fit_numpy
from pyclrender.compression.pca import principal_subspace


def reconstruct(X, basis, s, rng, mix, G=None, ridge=1e-3):
    """Rows of X from s entries each (weights as the precompute's), prior = the subspace mean."""
    mean, U = basis
    B, N = X.shape
    G = np.ones_like(X) if G is None else G
    lev = np.broadcast_to(leverage(U[None])[0], X.shape)
    p = sampling_probability(lev, G, mix)
    cols, ok = systematic(p, s, rng.uniform(size=B))
    vals = np.take_along_axis(X, cols, axis=1)
    W = np.where(ok, np.take_along_axis(G, cols, 1) ** 2 /
                 (s * np.take_along_axis(p, cols, 1)) / np.sum(G * G, 1, keepdims=True), 0)
    prior = np.broadcast_to(mean, X.shape).copy()
    x = fit_rows(prior, np.broadcast_to(U, (B,) + U.shape), cols, vals, W, ridge / N)
    return x, cols, ok


def test_systematic_sampling_follows_the_probabilities():
    rng = np.random.default_rng(0)
    p = np.zeros((2000, 50))
    p[:, 10:20] = 1.0
    p[:, 40] = 4.0
    p /= p.sum(1, keepdims=True)
    cols, ok = systematic(p, 7, rng.uniform(size=2000))
    assert ok.all() or (cols[~ok] == 40).all()          # only the heavy column can repeat
    picked = np.bincount(cols[ok], minlength=50)
    assert set(np.flatnonzero(picked)) <= set(range(10, 20)) | {40}
    assert np.all(np.diff(cols, axis=1) >= 0)
    empty, ok0 = systematic(np.zeros((3, 5)), 2, np.zeros(3))
    assert not ok0.any()


def test_planted_low_rank_rows_are_recovered_from_few_entries(rng):
    N, k, n_fit, n_test = 400, 4, 300, 200
    t = np.linspace(0, 1, N)
    modes = np.stack([np.sin((i + 1) * np.pi * t) for i in range(k)])       # smooth, like rows
    coef = rng.normal(size=(n_fit + n_test, k))
    clean = 0.5 + 0.2 * coef @ modes
    X = clean + 0.01 * rng.normal(size=clean.shape)
    mean, U, used = principal_subspace(X[:n_fit], k)
    assert used == k
    errs = []
    for s in (3 * k, 6 * k):
        x, _, _ = reconstruct(X[n_fit:], (mean, U), s, rng, mix=1.0)
        errs.append(np.sqrt(np.mean((x - clean[n_fit:]) ** 2)))
    assert errs[0] < 0.02 and errs[1] < errs[0] * 1.05
    # the prior alone (no entries) is far worse
    assert np.sqrt(np.mean((mean - clean[n_fit:]) ** 2)) > 5 * errs[0]


def test_leverage_beats_uniform_entries_on_a_shadow_edge(rng):
    # Rows are visibilities with a shadow edge whose position varies a little from row to row:
    # their subspace is concentrated around the edge, which uniform entries mostly miss.
    N, n_fit, n_test, k = 512, 400, 300, 6
    j = np.arange(N)
    edges = rng.uniform(240, 272, n_fit + n_test)
    X = (j[None, :] < edges[:, None]).astype(np.float64)
    mean, U, used = principal_subspace(X[:n_fit], k)
    out = {}
    for mix in (1.0, 0.0):               # leverage, uniform (G = 1: the G share is uniform)
        x, _, _ = reconstruct(X[n_fit:], (mean, U), 2 * k, np.random.default_rng(5), mix)
        out[mix] = np.sqrt(np.mean((np.clip(x, 0, 1) - X[n_fit:]) ** 2))
    assert out[1.0] < 0.7 * out[0.0], out


def test_heldout_check_flags_rows_outside_the_subspace(rng):
    N, k = 300, 3
    t = np.linspace(0, 1, N)
    modes = np.stack([np.cos((i + 1) * np.pi * t) for i in range(k)])
    X = 0.5 + 0.2 * rng.normal(size=(400, k)) @ modes
    mean, U, _ = principal_subspace(X[:300], k)
    test = X[300:].copy()
    bad = np.zeros(len(test), bool)
    bad[::4] = True
    test[bad] = rng.uniform(0, 1, (bad.sum(), N))          # rows no subspace explains
    x, _, _ = reconstruct(test, (mean, U), 4 * k, rng, mix=1.0)
    hc, hok = systematic(np.full(test.shape, 1.0 / N), 16, rng.uniform(size=len(test)))
    err = heldout_error(x, hc, np.take_along_axis(test, hc, 1), np.ones_like(test), hok)
    assert err[bad].min() > 3 * err[~bad].max()


def test_refitting_to_the_heldout_entries_lowers_the_error(rng):
    # Rows in a planted subspace, seen through noisy entries: once the held-out entries have
    # given the check, fitting them too (more entries a coefficient) brings the rows closer.
    N, k, B, s, h = 256, 6, 400, 18, 8
    t = np.linspace(0, 1, N)
    modes = np.stack([np.sin((i + 1) * np.pi * t) for i in range(k)])
    U = np.linalg.qr(modes.T)[0].T[None]                                  # (1, k, N)
    mean = np.full(N, 0.5)
    clean = mean + (0.15 * rng.normal(size=(B, k))) @ U[0]
    noisy = np.clip(clean + 0.2 * rng.normal(size=clean.shape), 0, 1)
    G = rng.uniform(0.5, 1.5, (B, N))
    ch = choose_numpy(G, np.broadcast_to(leverage(U)[0], (B, N)), rng.uniform(size=B),
                      rng.uniform(size=B), s, h, 0.5)
    vals = np.take_along_axis(noisy, ch["cols"], 1)
    args = (G, mean[None], np.zeros((B, 1), int), np.ones((B, 1)), np.zeros(B, int), U,
            ch["cols"], ch["use"], vals, ch["W"], s, 1e-4)
    x0, e0 = fit_numpy(*args, refit=False)
    x1, e1 = fit_numpy(*args, refit=True)
    np.testing.assert_array_equal(e0, e1)                  # the check is the first fit's

    def off(x):                          # error away from the traced entries (kept exactly)
        m = np.ones((B, N), bool)
        np.put_along_axis(m, ch["cols"], False, 1)
        return np.sqrt(np.mean(((x - clean) ** 2)[m]))
    assert off(x1) < 0.92 * off(x0), (off(x1), off(x0))
