"""Direction sampling (kernels/sampling.h): kernels against the numpy references on every device,
chi-square goodness of fit of every sampler to its pdf (tests/chi2.py), pdf normalisation,
pdf(sample) consistency, unit length, and bad input."""
import numpy as np
import pytest
from scipy import integrate, stats

from chi2 import (SphereGrid, chi2_test, integrate_pdf, pooled_chi2, sidak_threshold,
                  warped_theta_edges)
from pyclrender.core.rng import uniform_numpy
from pyclrender.core.sampling import (KINDS, bench_sampling, ggx_d_numpy, pdf_device, pdf_numpy,
                                      reflect_local_numpy, sample_device, sample_ggx_numpy,
                                      sample_ggx_philox_device, sample_numpy)
from pyclrender.core.sampling import well_conditioned as sampling_well_conditioned


def wo_at(degrees: float) -> np.ndarray:
    t = np.radians(degrees)
    return np.array([np.sin(t), 0.0, np.cos(t)])


NORMAL, OBLIQUE, GRAZING = wo_at(0.0), wo_at(60.0), wo_at(80.0)


class Case:
    """One sampler setting and the grid its chi-square and integral use: the pole at the lobe's
    axis and rows warped towards it for sharp lobes, a break where the pdf jumps."""

    def __init__(self, kind, param=None, wo=None, warp=1.0, lobe=False, breaks=()):
        self.kind, self.param, self.wo = kind, param, wo
        axis = reflect_local_numpy(wo) if lobe else (0.0, 0.0, 1.0)
        self.grid = SphereGrid(warped_theta_edges(51, warp), 101, axis, breaks)
        deg = "" if wo is None else f"-wo{np.degrees(np.arccos(wo[2])):.0f}"
        self.id = f"{kind}{'' if param is None else f'-{param:g}'}{deg}"

    def pdf(self, wi):
        return pdf_numpy(self.kind, wi, self.wo, self.param)

    def sample(self, u):
        return sample_numpy(self.kind, u, self.wo, self.param)


def ggx_case(alpha, wo):
    # GGX's pdf jumps where the half vector meets the horizon: wi.z = -wo.z
    if alpha < 0.1:
        return Case("ggx", alpha, wo, warp=3.0, lobe=True)
    return Case("ggx", alpha, wo, breaks=(np.pi - np.arccos(wo[2]),))


CASES = [Case("uniform_sphere"), Case("cosine_hemisphere"),
         Case("phong", 1.0, NORMAL, lobe=True), Case("phong", 10.0, NORMAL, 2.0, True),
         Case("phong", 100.0, NORMAL, 2.5, True), Case("phong", 1000.0, NORMAL, 3.0, True),
         Case("phong", 10.0, OBLIQUE), Case("phong", 100.0, GRAZING, 2.5, True),
         Case("ward", 0.3, OBLIQUE), Case("ward", 0.1, NORMAL, 2.0, True),
         Case("ward", 0.02, OBLIQUE, 3.0, True),
         ggx_case(0.05, NORMAL), ggx_case(0.05, GRAZING), ggx_case(0.3, NORMAL),
         ggx_case(0.3, GRAZING), ggx_case(0.8, NORMAL), ggx_case(0.8, GRAZING),
         # cones of sphere lights: a wide one and a tiny one (rows warped to its axis)
         Case("cone", 0.5, breaks=(np.arccos(0.5),)),
         Case("cone", 0.002, warp=4.0, breaks=(np.arccos(1 - 0.002),))]
# one routine a kind, through the kernels (PoCL and other real devices, not Oclgrind)
DEVICE_CASES = [CASES[0], CASES[1], CASES[6], CASES[10], CASES[14], CASES[-1]]
N_CHI2_TESTS = len(CASES) + len(DEVICE_CASES) + 1  # Sidak: every chi2 of this file (+ rejection)
N_SAMPLES = 1_000_000


def case_ids(cases):
    return [c.id for c in cases]


def grid_uniforms(rng, n):
    """Uniforms on the 24-bit grid that philox.h produces, as float32."""
    return (rng.integers(0, 2 ** 24, size=(n, 2)) * 2.0 ** -24).astype(np.float32)


def well_conditioned(wi, wo):
    return np.ones(len(wi), bool) if wo is None else sampling_well_conditioned(wi, wo)


# ---- kernels against numpy --------------------------------------------------------------------

def tolerance(case):
    """(atol on directions, rtol on pdfs) of fp32 kernels against the float64 reference. Heitz's
    visible-normal sampling loses digits at the rim of the projected disk for small alpha."""
    if case.kind == "ggx" and case.param < 0.1:
        return 1e-4, 2e-4
    return 2e-5, 2e-5


@pytest.mark.parametrize("case", CASES, ids=case_ids(CASES))
def test_kernel_samples_match_numpy(rt, rng, case):
    n = 64 if rt.oclgrind else 20000
    u = grid_uniforms(rng, n)
    wo = None if case.wo is None else case.wo.astype(np.float32)
    dirs, pdf = sample_device(rt, case.kind, u, wo, case.param)
    want_dirs, want_pdf = sample_numpy(case.kind, u, wo, case.param)
    assert dirs.dtype == np.float32 and dirs.shape == (n, 3) and pdf.shape == (n,)
    # below the surface (discarded by callers) wi = -wo + 2(wo.h)h is ill-conditioned when wo.h
    # -> 0: compare there loosely, above it tightly
    above = want_dirs[:, 2] > 0.0 if case.wo is not None else np.ones(n, bool)
    atol, rtol = tolerance(case)
    np.testing.assert_allclose(dirs[above], want_dirs[above], atol=atol, rtol=0)
    np.testing.assert_allclose(pdf[above], want_pdf[above], rtol=rtol)
    np.testing.assert_allclose(dirs, want_dirs, atol=1e-3, rtol=0)
    ok = well_conditioned(want_dirs, case.wo)
    np.testing.assert_allclose(pdf[ok], want_pdf[ok], rtol=1e-3)


@pytest.mark.parametrize("case", CASES, ids=case_ids(CASES))
def test_kernel_pdf_matches_numpy(rt, rng, case):
    n = 64 if rt.oclgrind else 20000
    half = n // 2
    wo = None if case.wo is None else case.wo.astype(np.float32)
    # half the directions from the sampler itself (where the density lives), half uniform
    lobe, _ = sample_numpy(case.kind, grid_uniforms(rng, half), wo, case.param)
    wi = np.concatenate([lobe, sample_numpy("uniform_sphere", grid_uniforms(rng, n - half))[0]])
    wi = (wi / np.linalg.norm(wi, axis=1, keepdims=True)).astype(np.float32)
    got = pdf_device(rt, case.kind, wi, wo, case.param)
    want = pdf_numpy(case.kind, wi, wo, case.param)
    ok = well_conditioned(wi, case.wo)
    np.testing.assert_allclose(got[ok], want[ok], rtol=1e-4, atol=1e-7)
    assert np.all(np.isfinite(got)) and np.all(got >= 0.0)


@pytest.mark.parametrize("local_size", [1, 8])
def test_kernel_independent_of_batch_and_work_group(rt, rng, local_size):
    n = 40 if rt.oclgrind else 3000
    u = grid_uniforms(rng, n)
    wo = np.tile(OBLIQUE.astype(np.float32), (n, 1))
    whole = sample_device(rt, "ggx", u, wo, 0.3, local_size=local_size)
    parts = [sample_device(rt, "ggx", u[:13], wo[:13], 0.3, local_size=4),
             sample_device(rt, "ggx", u[13:], wo[13:], 0.3)]
    for got, want in zip(whole, zip(*parts)):
        np.testing.assert_array_equal(got, np.concatenate(want))


def test_shared_wo_equals_one_wo_per_item(rt, rng):
    n = 32 if rt.oclgrind else 1000
    u = grid_uniforms(rng, n)
    wo = OBLIQUE.astype(np.float32)
    for kind, param in (("phong", 30.0), ("ward", 0.2), ("ggx", 0.2)):
        shared = sample_device(rt, kind, u, wo, param)
        each = sample_device(rt, kind, u, np.tile(wo, (n, 1)), param)
        np.testing.assert_array_equal(shared[0], each[0])
        np.testing.assert_array_equal(pdf_device(rt, kind, shared[0], wo, param),
                                      pdf_device(rt, kind, shared[0], np.tile(wo, (n, 1)), param))


def test_philox_ggx_kernel_matches_numpy_from_the_same_streams(rt, rng):
    n, seed, base, sample = (48 if rt.oclgrind else 4000), 20261213, 5, 3
    wo, _ = sample_numpy("cosine_hemisphere", grid_uniforms(rng, n))
    wo = wo.astype(np.float32)
    dirs, pdf = sample_ggx_philox_device(rt, seed, base, n, sample, 0.3, wo)
    u = uniform_numpy(seed, np.arange(base, base + n), sample + 1, 2)[:, sample]
    want_dirs, want_pdf = sample_ggx_numpy(u, wo.astype(np.float64), 0.3)
    above = want_dirs[:, 2] > 0
    np.testing.assert_allclose(dirs[above], want_dirs[above], atol=2e-5, rtol=0)
    np.testing.assert_allclose(pdf[above], want_pdf[above], rtol=2e-5)


def test_bench_sampling_runs_the_philox_kernel(rt):
    if rt.oclgrind:
        pytest.skip("a benchmark on the simulator measures nothing")
    run = bench_sampling(rt, 4096)
    run()
    run()
    with pytest.raises(ValueError, match="n must be"):
        bench_sampling(rt, 0)


def test_kernel_empty_batch_is_noop(rt):
    dirs, pdf = sample_device(rt, "ggx", np.zeros((0, 2)), NORMAL, 0.3)
    assert dirs.shape == (0, 3) and pdf.shape == (0,)
    assert pdf_device(rt, "ward", np.zeros((0, 3)), NORMAL, 0.3).shape == (0,)
    assert sample_ggx_philox_device(rt, 1, 0, 0, 0, 0.3, NORMAL)[0].shape == (0, 3)


@pytest.mark.parametrize("case", DEVICE_CASES, ids=case_ids(DEVICE_CASES))
def test_chi2_of_kernel_samples(rt, rng, case, tmp_path):
    if rt.oclgrind:
        pytest.skip("2e5 samples are too many for the simulator; its output is checked "
                    "against numpy above")
    u = grid_uniforms(rng, 200_000)
    wo = None if case.wo is None else case.wo.astype(np.float32)
    dirs, _ = sample_device(rt, case.kind, u, wo, case.param)
    result = chi2_test(dirs, case.pdf, case.grid, n_tests=N_CHI2_TESTS)
    assert result.ok, result.report(tmp_path)


# ---- the harness itself -----------------------------------------------------------------------

def test_harness_cell_integrals_are_the_cells_solid_angles():
    grid = SphereGrid(warped_theta_edges(7, 2.0), n_phi=5, axis=(0.3, -0.4, 0.866),
                      breaks=(1.0,))
    e = grid.theta_edges
    exact = (np.cos(e[:-1]) - np.cos(e[1:]))[:, None] * np.full(5, 2 * np.pi / 5)
    np.testing.assert_allclose(grid.cell_integrals(lambda w: np.ones(len(w))), exact, rtol=1e-12)


def test_harness_bins_directions_into_their_cells():
    axis = np.array([0.0, 0.6, 0.8])
    grid = SphereGrid(warped_theta_edges(9), n_phi=4, axis=axis)
    counts = grid.histogram(np.array([axis, -axis]))
    assert counts[0].sum() == 1 and counts[-1].sum() == 1 and counts.sum() == 2


def test_harness_pooled_chi2_agrees_with_scipy_and_pools_small_cells():
    observed = np.array([12, 9, 30, 41, 2, 1, 0])
    expected = np.array([10.0, 11.0, 35.0, 35.5, 1.5, 1.5, 0.5])
    stat, dof, p = pooled_chi2(observed, expected)
    # the three cells expecting < 5 pool into one expecting 3.5, itself below 5 and merged
    # into the smallest remaining cell (10 + 3.5)
    o = np.array([12 + 3, 9, 30, 41])
    e = np.array([10 + 3.5, 11.0, 35.0, 35.5])
    want = stats.chisquare(o, e)
    assert dof == 3 and np.isclose(stat, want.statistic) and np.isclose(p, want.pvalue)
    assert np.isclose(sidak_threshold(0.01, 1), 0.01)
    assert np.isclose(1 - (1 - sidak_threshold(0.01, 20)) ** 20, 0.01)


# ---- statistics of the numpy references ----------------------------------------------------------

@pytest.mark.parametrize("case", CASES, ids=case_ids(CASES))
def test_chi2_goodness_of_fit(rng, case, tmp_path):
    dirs, _ = case.sample(rng.random((N_SAMPLES, 2)))
    result = chi2_test(dirs, case.pdf, case.grid, n_tests=N_CHI2_TESTS)
    assert result.ok, result.report(tmp_path)


def test_chi2_rejects_a_wrong_pdf(rng, tmp_path):
    """The harness can fail: Phong n = 10 samples judged against the n = 12 pdf; a failure
    leaves its observed and expected counts in files."""
    dirs, _ = sample_numpy("phong", rng.random((N_SAMPLES, 2)), NORMAL, 10.0)
    grid = SphereGrid(warped_theta_edges(51, 2.0), axis=reflect_local_numpy(NORMAL))
    result = chi2_test(dirs, lambda w: pdf_numpy("phong", w, NORMAL, 12.0), grid,
                       n_tests=N_CHI2_TESTS)
    assert not result.ok and result.p_value < 1e-6, result.message
    message = result.report(tmp_path, "phong")
    saved = np.load(tmp_path / "phong.npz")
    np.testing.assert_array_equal(saved["observed"], grid.histogram(dirs))
    np.testing.assert_array_equal(saved["expected"], result.expected)
    assert saved["observed"].sum() == N_SAMPLES and str(tmp_path / "phong") in message
    table = np.loadtxt(tmp_path / "phong.csv", delimiter=",", skiprows=1)
    assert table.shape == (saved["observed"].size, 4) and table[:, 2].sum() == N_SAMPLES


def test_chi2_rejects_samples_where_the_pdf_is_zero(rng):
    dirs, _ = sample_numpy("uniform_sphere", rng.random((10_000, 2)))
    result = chi2_test(dirs, lambda w: pdf_numpy("cosine_hemisphere", w), SphereGrid())
    assert not result.ok and "pdf is 0" in result.message


@pytest.mark.parametrize("case", CASES, ids=case_ids(CASES))
def test_pdf_integrates_to_one_and_is_nonnegative(rng, case):
    assert abs(integrate_pdf(case.pdf, case.grid) - 1.0) < 1e-3
    wi, _ = sample_numpy("uniform_sphere", rng.random((100_000, 2)))
    values = case.pdf(wi)
    assert np.all(np.isfinite(values)) and np.all(values >= 0.0)


@pytest.mark.parametrize("case", CASES, ids=case_ids(CASES))
def test_samples_unit_and_sample_pdf_equals_pdf_function(rng, case):
    dirs, pdf = case.sample(rng.random((100_000, 2)))
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-12)
    assert np.all(pdf > 0.0)
    np.testing.assert_allclose(case.pdf(dirs), pdf, rtol=1e-6)


def test_kernel_samples_unit_and_consistent_with_kernel_pdf(rt, rng):
    n = 64 if rt.oclgrind else 20000
    for case in CASES:
        wo = None if case.wo is None else case.wo.astype(np.float32)
        dirs, pdf = sample_device(rt, case.kind, grid_uniforms(rng, n), wo, case.param)
        np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-6)
        above = dirs[:, 2] > 0.0 if case.wo is not None else np.ones(n, bool)
        again = pdf_device(rt, case.kind, dirs, wo, case.param)
        np.testing.assert_allclose(again[above], pdf[above], rtol=2e-3, err_msg=case.id)


# ---- closed-form moments: oracles that share no code with the samplers --------------------------

def test_closed_form_moments(rng):
    u = rng.random((400_000, 2))
    tol = 5.0 / np.sqrt(len(u))
    z = sample_numpy("cosine_hemisphere", u)[0][:, 2]
    assert abs(z.mean() - 2.0 / 3.0) < tol  # E[cos] = 2/3 under cos/pi
    for n in (0.0, 5.0, 200.0):
        d = sample_numpy("phong", u, OBLIQUE, n)[0]
        c = d @ reflect_local_numpy(OBLIQUE)
        assert abs(c.mean() - (n + 1) / (n + 2)) < tol  # E[cos a] under (n+1)/(2pi) cos^n
    d = sample_numpy("uniform_sphere", u)[0]
    assert np.all(np.abs(d.mean(axis=0)) < tol) and abs((d[:, 2] ** 2).mean() - 1 / 3) < tol


def test_ggx_normal_distribution_projects_to_one():
    """int D(h) cos(theta_h) dh = 1 over the hemisphere (Walter et al. 2007), by scipy."""
    for alpha in (0.05, 0.3, 0.8):
        def f(t):
            h = np.array([np.sin(t), 0.0, np.cos(t)])
            return ggx_d_numpy(h, alpha) * np.cos(t) * np.sin(t) * 2 * np.pi
        value, _ = integrate.quad(f, 0, np.pi / 2, points=[alpha], limit=200)
        assert abs(value - 1.0) < 1e-6


# ---- bad input -----------------------------------------------------------------------------------

@pytest.mark.parametrize("call, match", [
    (lambda: sample_numpy("lambert", np.zeros((1, 2))), "kind"),
    (lambda: sample_numpy("phong", np.zeros((1, 2)), NORMAL), "param"),
    (lambda: sample_numpy("ward", np.zeros((1, 2)), NORMAL, -0.1), "param"),
    (lambda: sample_numpy("ggx", np.zeros((1, 2)), NORMAL, 0.0), "param"),
    (lambda: sample_numpy("phong", np.zeros((1, 2)), NORMAL, float("nan")), "param"),
    (lambda: sample_numpy("uniform_sphere", np.zeros((1, 2)), None, 3.0), "param"),
    (lambda: sample_numpy("ggx", np.zeros((1, 2)), None, 0.3), "wo"),
    (lambda: sample_numpy("ggx", np.zeros((1, 2)), np.array([0.0, 0.0, 2.0]), 0.3), "wo"),
    (lambda: sample_numpy("ggx", np.zeros((1, 2)), np.array([0.0, 0.0, -1.0]), 0.3), "wo"),
    (lambda: sample_numpy("ggx", np.zeros((3, 2)), np.tile(NORMAL, (2, 1)), 0.3), "wo"),
    (lambda: sample_numpy("uniform_sphere", np.full((1, 2), 1.0)), "u"),
    (lambda: sample_numpy("uniform_sphere", np.zeros((4, 3))), "u"),
    (lambda: pdf_numpy("uniform_sphere", np.zeros((4, 2))), "wi"),
])
def test_bad_input_is_refused(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_device_refuses_bad_input(rt):
    with pytest.raises(ValueError, match="param"):
        sample_device(rt, "ggx", np.zeros((1, 2)), NORMAL, -1.0)
    with pytest.raises(ValueError, match="kind"):
        pdf_device(rt, "beckmann", np.array([NORMAL]), NORMAL, 0.3)


def test_every_kind_has_a_case():
    assert {c.kind for c in CASES} == set(KINDS)
