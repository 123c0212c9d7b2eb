"""Real SH (kernels/sh.cl, pyclrender/core/sh.py): convention, SciPy oracle, orthonormality,
known integrals, kernel == numpy on every device, batch/work-group independence, bad input."""
import math
import re

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.special import gamma, sph_harm_y

from pyclrender.core.sh import (MAX_LMAX, bench_sh, n_coeffs, lmax_from_n_bands, random_dirs,
                                recurrence_tables, sh_eval_device, sh_eval_numpy, sh_index,
                                sh_project_numpy, special_dirs, sphere_quadrature)
from pyclrender.device import kernel_dir
from pyclrender.selfcheck import _CHECKS

FOUR_PI = 4.0 * math.pi


def real_sh_from_scipy(dirs, lmax):
    """Independent oracle: SciPy's complex Y_l^m (with Condon-Shortley phase) turned into the
    real basis without it: Y_lm = sqrt(2) (-1)^m Re Y_l^m, Y_l,-m = sqrt(2) (-1)^m Im Y_l^m."""
    theta = np.arctan2(np.hypot(dirs[:, 0], dirs[:, 1]), dirs[:, 2])  # arccos(z) is poor near poles
    phi = np.arctan2(dirs[:, 1], dirs[:, 0])
    out = np.empty((len(dirs), (lmax + 1) ** 2))
    for l in range(lmax + 1):
        out[:, sh_index(l, 0)] = sph_harm_y(l, 0, theta, phi).real
        for m in range(1, l + 1):
            y = math.sqrt(2.0) * (-1) ** m * sph_harm_y(l, m, theta, phi)
            out[:, sh_index(l, m)] = y.real
            out[:, sh_index(l, -m)] = y.imag
    return out


def test_index_and_counts():
    assert [n_coeffs(l) for l in range(9)] == [1, 4, 9, 16, 25, 36, 49, 64, 81]
    assert sh_index(0, 0) == 0 and sh_index(1, -1) == 1 and sh_index(8, 8) == 80
    assert lmax_from_n_bands(5) == 4 and n_coeffs(lmax_from_n_bands(5)) == 25


def test_low_bands_are_sloans_real_polynomials(rng):
    d = np.concatenate([special_dirs(), random_dirs(rng, 50)])
    x, y, z = d.T
    c0, c1 = math.sqrt(1 / FOUR_PI), math.sqrt(3 / FOUR_PI)
    c2, c20 = math.sqrt(15 / FOUR_PI), math.sqrt(5 / (16 * math.pi))
    c22 = math.sqrt(15 / (16 * math.pi))
    want = np.stack([np.full_like(x, c0), c1 * y, c1 * z, c1 * x,
                     c2 * x * y, c2 * y * z, c20 * (3 * z * z - 1), c2 * x * z,
                     c22 * (x * x - y * y)], axis=1)
    np.testing.assert_allclose(sh_eval_numpy(d, 2), want, rtol=0, atol=1e-14)


def test_numpy_matches_scipy_real_basis_for_all_l_up_to_8(rng):
    d = np.concatenate([special_dirs(), random_dirs(rng, 400),
                        [[0, 0, 1], [1e-9, 0, 1 - 5e-19], [0, 0, -1]]])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    want = real_sh_from_scipy(d, MAX_LMAX)
    np.testing.assert_allclose(sh_eval_numpy(d, MAX_LMAX), want, rtol=0, atol=1e-10)
    for lmax in range(MAX_LMAX):  # a lower lmax is a prefix of the full vector
        np.testing.assert_array_equal(sh_eval_numpy(d, lmax),
                                      sh_eval_numpy(d, 8)[:, :n_coeffs(lmax)])


def test_poles_are_zonal_with_closed_form_values():
    poles = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    y = sh_eval_numpy(poles, MAX_LMAX)
    for l in range(MAX_LMAX + 1):
        for m in range(-l, l + 1):
            i = sh_index(l, m)
            if m == 0:
                want = np.array([1, (-1) ** l]) * math.sqrt((2 * l + 1) / FOUR_PI)
                np.testing.assert_allclose(y[:, i], want, rtol=1e-14)
            else:
                assert np.all(y[:, i] == 0.0)


def _kernel_dirs(rt, rng):
    return np.concatenate([special_dirs(), [[0, 0, 1], [0, 0, -1]],
                           random_dirs(rng, 20 if rt.oclgrind else 2000)])


@pytest.mark.parametrize("lmax", range(MAX_LMAX + 1))
def test_kernel_matches_numpy(rt, rng, lmax):
    d = _kernel_dirs(rt, rng)
    got = sh_eval_device(rt, d, lmax)
    assert got.shape == (len(d), n_coeffs(lmax)) and got.dtype == np.float32
    want = sh_eval_numpy(d.astype(np.float32), lmax)
    scale = np.max(np.abs(want))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5 * scale)


def test_kernel_is_exactly_zonal_at_the_poles(rt):
    y = sh_eval_device(rt, np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]), MAX_LMAX)
    zonal = np.array([sh_index(l, 0) for l in range(MAX_LMAX + 1)])
    assert np.all(np.delete(y, zonal, axis=1) == 0.0)
    l = np.arange(MAX_LMAX + 1)
    np.testing.assert_allclose(y[:, zonal], np.stack([np.ones(9), (-1.0) ** l])
                               * np.sqrt((2 * l + 1) / FOUR_PI), rtol=2e-6)


def test_quadrature_integrates_monomials_up_to_degree_16():
    d, w = sphere_quadrature(16)
    for a in range(17):
        for b in range(17 - a):
            for c in range(17 - a - b):
                got = np.sum(w * d[:, 0] ** a * d[:, 1] ** b * d[:, 2] ** c)
                want = 0.0
                if a % 2 == b % 2 == c % 2 == 0:  # Folland, Amer. Math. Monthly 108 (2001)
                    want = 2 * gamma((a + 1) / 2) * gamma((b + 1) / 2) * gamma((c + 1) / 2) \
                        / gamma((a + b + c + 3) / 2)
                assert abs(got - want) < 1e-12, (a, b, c, got, want)
    dh, wh = sphere_quadrature(9, hemisphere=True)
    assert abs(wh.sum() - 2 * math.pi) < 1e-13 and np.all(dh[:, 2] > 0)
    assert abs(np.sum(wh * dh[:, 2]) - math.pi) < 1e-13


def test_orthonormal_by_quadrature_numpy():
    d, w = sphere_quadrature(2 * MAX_LMAX)
    y = sh_eval_numpy(d, MAX_LMAX)
    np.testing.assert_allclose((y * w[:, None]).T @ y, np.eye(81), rtol=0, atol=1e-10)


def test_orthonormal_by_quadrature_kernel(rt):
    d, w = sphere_quadrature(2 * MAX_LMAX)
    y = sh_eval_device(rt, d, MAX_LMAX).astype(np.float64)
    np.testing.assert_allclose((y * w[:, None]).T @ y, np.eye(81), rtol=0, atol=1e-5)


def test_orthonormality_detects_a_rule_too_coarse():
    # The exactness claim is tight: one Gauss node fewer breaks the Gram matrix visibly.
    d, w = sphere_quadrature(2 * MAX_LMAX - 2)
    y = sh_eval_numpy(d, MAX_LMAX)
    assert np.max(np.abs((y * w[:, None]).T @ y - np.eye(81))) > 1e-3


def test_projection_of_a_constant_is_only_y00():
    d, w = sphere_quadrature(2 * MAX_LMAX)
    coeffs = sh_project_numpy(np.full(len(d), 2.5), d, w, MAX_LMAX)
    want = np.zeros(81)
    want[0] = math.sqrt(FOUR_PI) * 2.5
    np.testing.assert_allclose(coeffs, want, rtol=0, atol=1e-12)
    rgb = sh_project_numpy(np.ones((len(d), 3)) * [1.0, 2.0, 3.0], d, w, 2)
    assert rgb.shape == (9, 3)
    np.testing.assert_allclose(rgb[0], math.sqrt(FOUR_PI) * np.array([1.0, 2.0, 3.0]), rtol=1e-13)


def ramamoorthi_hanrahan_a(l):
    """A_l of the clamped cosine (Ramamoorthi & Hanrahan 2001, eq. 8), from its closed form:
    pi, 2pi/3 for l = 0, 1; 0 for odd l > 1;
    else 2pi (-1)^(l/2-1) / ((l+2)(l-1)) * l! / (2^l (l/2)!^2)."""
    if l == 0:
        return math.pi
    if l == 1:
        return 2 * math.pi / 3
    if l % 2:
        return 0.0
    return (2 * math.pi * (-1) ** (l // 2 - 1) / ((l + 2) * (l - 1))
            * math.factorial(l) / (2 ** l * math.factorial(l // 2) ** 2))


def test_clamped_cosine_projection_gives_ramamoorthi_hanrahan_coefficients():
    # max(0, z) is the polynomial z on the upper hemisphere, where the rule is exact.
    d, w = sphere_quadrature(MAX_LMAX + 1, hemisphere=True)
    coeffs = sh_project_numpy(d[:, 2], d, w, MAX_LMAX)
    # The convolution factor A_l = sqrt(4 pi / (2l+1)) * (l-th zonal coefficient), so
    # coefficient (l, 0) = A_l sqrt((2l+1) / (4 pi)); every m != 0 vanishes by symmetry.
    assert [ramamoorthi_hanrahan_a(l) for l in range(5)] == pytest.approx(
        [math.pi, 2 * math.pi / 3, math.pi / 4, 0.0, -math.pi / 24], abs=1e-15)
    want = np.zeros(81)
    for l in range(MAX_LMAX + 1):
        want[sh_index(l, 0)] = ramamoorthi_hanrahan_a(l) * math.sqrt((2 * l + 1) / FOUR_PI)
    np.testing.assert_allclose(coeffs, want, rtol=0, atol=1e-13)


def test_band_energy_obeys_the_addition_theorem(rng):
    y = sh_eval_numpy(random_dirs(rng, 500), MAX_LMAX)
    for l in range(MAX_LMAX + 1):
        band = y[:, l * l:(l + 1) ** 2]
        np.testing.assert_allclose(np.sum(band ** 2, axis=1), (2 * l + 1) / FOUR_PI, rtol=1e-13)


def test_kernel_band_energy_obeys_the_addition_theorem(rt, rng):
    y = sh_eval_device(rt, _kernel_dirs(rt, rng), MAX_LMAX).astype(np.float64)
    for l in range(MAX_LMAX + 1):
        band = y[:, l * l:(l + 1) ** 2]
        np.testing.assert_allclose(np.sum(band ** 2, axis=1), (2 * l + 1) / FOUR_PI, rtol=1e-5)


def test_band_energy_of_a_function_is_rotation_invariant(rng):
    d, w = sphere_quadrature(2 * MAX_LMAX)
    f = rng.standard_normal(81)
    rot = Rotation.random(random_state=rng).as_matrix()
    g = sh_project_numpy(sh_eval_numpy(d @ rot, MAX_LMAX) @ f, d, w, MAX_LMAX)  # f(R^T d)
    assert np.max(np.abs(g - f)) > 0.1  # the rotation really mixed coefficients within bands
    for l in range(MAX_LMAX + 1):
        band = slice(l * l, (l + 1) ** 2)
        np.testing.assert_allclose(np.sum(g[band] ** 2), np.sum(f[band] ** 2), rtol=1e-10)


@pytest.mark.parametrize("local_size", [1, 8])
def test_identical_for_batch_and_work_group_sizes(rt, rng, local_size):
    d = _kernel_dirs(rt, rng)
    whole = sh_eval_device(rt, d, MAX_LMAX)
    np.testing.assert_array_equal(sh_eval_device(rt, d, MAX_LMAX, local_size=local_size, batch=7),
                                  whole)
    np.testing.assert_array_equal(sh_eval_device(rt, d[:5], MAX_LMAX, local_size=local_size),
                                  whole[:5])


def test_empty_batch_is_noop(rt):
    assert sh_eval_device(rt, np.zeros((0, 3)), 4).shape == (0, 25)
    assert sh_eval_numpy(np.zeros((0, 3)), 4).shape == (0, 25)


@pytest.mark.parametrize("bad", [-1, 9, 2.5, "3", True, None])
def test_bad_lmax_is_refused(bad):
    d = np.array([[0.0, 0.0, 1.0]])
    for call in (lambda: sh_eval_numpy(d, bad), lambda: n_coeffs(bad),
                 lambda: sh_project_numpy([1.0], d, [1.0], bad)):
        with pytest.raises(ValueError, match="lmax"):
            call()


def test_bad_lmax_is_refused_before_the_device(rt):
    with pytest.raises(ValueError, match="lmax"):
        sh_eval_device(rt, np.array([[0.0, 0.0, 1.0]]), 9)
    with pytest.raises(ValueError, match="lmax"):
        bench_sh(rt, 4, lmax=-1)


def test_bad_dirs_are_refused():
    with pytest.raises(ValueError, match=r"dirs must have shape \(n, 3\)"):
        sh_eval_numpy(np.zeros((4, 2)), 2)
    with pytest.raises(ValueError, match=r"dirs must be unit vectors; dirs\[1\]"):
        sh_eval_numpy([[0, 0, 1], [0, 0, 2]], 2)
    with pytest.raises(ValueError, match="non-finite"):
        sh_eval_numpy([[0, 0, np.nan]], 2)
    with pytest.raises(ValueError, match="weights"):
        sh_project_numpy([1.0, 2.0], [[0, 0, 1], [0, 0, -1]], [1.0], 2)


def test_header_tables_are_the_recurrence_constants():
    text = (kernel_dir() / "sh.h").read_text()
    for name, want in zip(("SH_DIAG", "SH_A", "SH_B"), recurrence_tables(MAX_LMAX)):
        body = re.search(name + r"\[[^\]]*\] = \{(.*?)\};", text, re.S).group(1)
        body = re.sub(r"/\*.*?\*/", "", body, flags=re.S)
        got = np.array([float(v.strip().rstrip("f")) for v in body.split(",") if v.strip()])
        np.testing.assert_array_equal(got.astype(np.float32), want.astype(np.float32), err_msg=name)


def test_bench_runs_and_selfcheck_passes(rt):
    bench_sh(rt, 16 if rt.oclgrind else 4096)()
    # _CHECKS, not registered(): the latter also imports sibling modules, which may not exist yet.
    error, tol = _CHECKS["sh: eval l<=8 vs numpy"](rt)
    assert error <= tol
