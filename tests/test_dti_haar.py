"""The run-time model's sparse Haar residual (pyclrender/animation/haar.py): the transform is
orthonormal and its basis functions are what the layout says; dti_rec_residual, dti_haar_light
and dti_shade with a residual equal their numpy references on every device; a full residual
makes the run-time model relight exactly as the reconstructed rows do, and the default one
relights closer to them than none.

Bounds: the kernels transform in float32 where the references work in float64, so kept indices
may differ only where two magnitudes are within 1e-4 relative of the m-th largest; values at the
indices both keep agree to 1e-5 of the row's scale."""
import numpy as np
import pyopencl as cl
import pytest

from pyclrender.animation.entries import ShadeInputs, haar_light_device, shade_device, shade_numpy
from pyclrender.animation.haar import (RMAX, basis_at, default_coefficients, dequantize,
                                       haar_rows, largest, padded_length, quantize,
                                       residual_numpy)
from pyclrender.animation.lights import parse_light
from pyclrender.animation.precompute import Settings, precompute_animation
from pyclrender.animation.rows_device import RowKernels
from pyclrender.animation.session import DTISession
from pyclrender.device import get_runtime
from pyclrender.scene import load_scene


def test_padded_length_and_default_count():
    assert [padded_length(n) for n in (1, 2, 3, 96, 128, 129, 4096)] == \
        [1, 2, 4, 128, 128, 256, 4096]
    assert default_coefficients(4096) == 256 and default_coefficients(512) == 64 and \
        default_coefficients(96) == 16 and default_coefficients(1 << 16) == 256


def test_transform_is_orthonormal_and_its_basis_is_the_documented_layout(rng):
    N = 13
    Nh = padded_length(N)
    X = rng.normal(size=(6, N))
    H = haar_rows(X, Nh)
    np.testing.assert_allclose((H ** 2).sum(1), (X ** 2).sum(1), rtol=1e-12)
    B = basis_at(np.arange(Nh)[None], Nh, np.arange(Nh))[0]          # (Nh basis, Nh cols)
    np.testing.assert_allclose(B @ B.T, np.eye(Nh), atol=1e-12)
    np.testing.assert_allclose(H @ B, np.pad(X, ((0, 0), (0, Nh - N))), atol=1e-12)
    # index 5 of 16: h = 4, span 4, start 4: +1/2 on columns 4, 5 and -1/2 on 6, 7
    np.testing.assert_allclose(B[5], [0] * 4 + [0.5, 0.5, -0.5, -0.5] + [0] * 8)


def test_largest_keeps_the_biggest_magnitudes_ties_to_the_lower_index():
    H = np.array([[0.1, -3.0, 2.0, -2.0, 2.0, 0.0, 1.0, 0.5]])
    idx, val = largest(H, 3)
    np.testing.assert_array_equal(idx, [[1, 2, 3]])
    np.testing.assert_array_equal(val, [[-3.0, 2.0, -2.0]])


def test_a_full_residual_restores_the_rows(rng):
    n, N, C, K = 10, 24, 3, 2
    T = rng.normal(size=(n, N))
    tb = rng.normal(size=(C, K + 1, N))
    labels = rng.integers(-1, C, n)
    coef = rng.normal(size=(n, K))
    idx, val = residual_numpy(T, tb, labels, coef, padded_length(N))
    got = np.einsum("nm,nmc->nc", val, basis_at(idx, padded_length(N), np.arange(N)))
    ok = labels >= 0
    model = tb[labels[ok], 0] + np.einsum("nk,nkc->nc", coef[ok], tb[labels[ok], 1:])
    np.testing.assert_allclose(model + got[ok], T[ok], atol=1e-10)
    assert not got[~ok].any()


def up(rt, a):
    return cl.Buffer(rt.ctx, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
                     hostbuf=np.ascontiguousarray(a))


@pytest.mark.parametrize("N, most", [(100, False), (128, False), (1000, True)],
                         ids=["padded", "unpadded", "rmax"])
def test_residual_kernel_equals_numpy(rt, rng, N, most):
    n, C, K, m = (6, 2, 3, 8) if rt.oclgrind else (300, 5, 6, 16)
    if most:                                 # the kernel's largest heap (PoCL; Oclgrind: 32)
        n, m = (3, 32) if rt.oclgrind else (100, RMAX)
    G = rng.uniform(0, 2, (n, N)).astype(np.float32)
    x = rng.uniform(0, 1, (n, N)).astype(np.float32)
    x[:, N // 3: N // 2] = 0                                  # a shadow: a local residual
    tb = rng.normal(scale=0.3, size=(C, K + 1, N)).astype(np.float32)
    labels = rng.integers(0, C, n).astype(np.int32)
    labels[::5] = -1
    coef = rng.normal(size=(n, K)).astype(np.float32)
    rk = RowKernels(rt, np.zeros((1, N), np.uint8), np.zeros((1, 1, N), np.float32),
                    np.full((1, N), 1.0 / N, np.float32), tbasis=tb)
    idx, val = rk.residual(up(rt, G), up(rt, x), labels, coef, m)
    ri, rv = residual_numpy(G.astype(np.float64) * x, tb, labels, coef, m)
    assert idx.dtype == np.uint16 and val.dtype == np.float32
    assert (np.diff(idx.astype(int), axis=1) > 0).all()          # sorted, distinct
    for b in range(n):
        mine, ref = set(idx[b].tolist()), set(ri[b].tolist())
        if labels[b] < 0:
            assert not val[b].any()
            continue
        scale = float(np.abs(rv[b]).max())
        kth = float(np.min(np.abs(rv[b])))
        for j in mine ^ ref:                                       # only near-ties differ
            other = val[b][idx[b] == j] if j in mine else rv[b][ri[b] == j]
            assert abs(abs(float(other[0])) - kth) <= 1e-4 * scale
        common = sorted(mine & ref)
        np.testing.assert_allclose(val[b][np.isin(idx[b], common)],
                                   rv[b][np.isin(ri[b], common)], atol=1e-5 * scale)


def test_haar_light_kernel_equals_numpy(rt, rng):
    N = 37 if rt.oclgrind else 1000
    Nh = padded_length(N)
    L = rng.uniform(0, 3, (N, 3)).astype(np.float32)
    d_h = rt.scratch(12 * Nh)
    haar_light_device(rt, N, up(rt, L), rt.scratch(12 * Nh), d_h)
    got = np.empty((Nh, 3), np.float32)
    cl.enqueue_copy(rt.queue, got, d_h)
    want = haar_rows(L.T.astype(np.float64), Nh).T
    np.testing.assert_allclose(got, want, atol=1e-5 * np.abs(want).max())


def test_shading_with_a_residual_equals_numpy(rt, rng):
    C, K, N, P, m = (3, 2, 40, 20, 4) if rt.oclgrind else (12, 6, 500, 2000, 16)
    Nh = padded_length(N)
    # values as storage format 3 keeps them: half floats over a row scale (rows' scales differ)
    half, scale = quantize(rng.normal(size=(P, m)) * rng.uniform(0.1, 10, (P, 1)))
    s = ShadeInputs(labels=rng.integers(-1, C, P).astype(np.int32),
                    coef=rng.normal(size=(P, K)).astype(np.float32),
                    colour=rng.uniform(0, 2, (P, 3)).astype(np.float32),
                    basis=rng.normal(size=(C, K + 1, N)).astype(np.float32),
                    radiance=rng.uniform(0, 1, (N, 3)).astype(np.float32),
                    direct=rng.uniform(0, 1, (P, 3)).astype(np.float32),
                    ridx=np.sort(rng.permutation(Nh)[:m] * np.ones((P, 1), int), axis=1)
                    .astype(np.uint16),
                    rval=half, rscale=scale)
    assert s.rval.dtype == np.float16 and s.rscale.shape == (P,)
    ind, beauty = shade_device(rt, s)
    want_ind, want_b = shade_numpy(s)
    without, _ = shade_numpy(ShadeInputs(**{**s.__dict__, "ridx": None, "rval": None,
                                            "rscale": None}))
    scale = np.abs(want_ind).max()
    np.testing.assert_allclose(ind, want_ind, atol=1e-5 * scale)
    np.testing.assert_allclose(beauty, want_b, atol=1e-5 * scale)
    assert np.abs(want_ind - without).max() > 1e-2 * scale       # the residual counts
    assert np.all(ind[s.labels < 0] == 0)


def test_shading_reads_every_finite_half_float_exactly(rt):
    """dti_shade turns the stored half floats' bits into floats by integer moves (PoCL's
    vload_half was 4x slower): every finite half, subnormals, zeros and signs included, comes
    out as numpy's float16 -> float32 does, exactly (one coefficient a row, light 1, scale 1)."""
    bits = np.arange(1 << 16, dtype=np.uint32)
    bits = bits[(bits & 0x7C00) != 0x7C00].astype(np.uint16)          # no inf, no NaN
    if rt.oclgrind:   # the edge cases and a strided sample
        bits = np.unique(np.concatenate([bits[::97], [0, 1, 0x3FF, 0x400, 0x3C00, 0x7BFF,
                                                      0x8000, 0x8001, 0x83FF, 0xFBFF]]))
        bits = bits.astype(np.uint16)
    P = len(bits)
    s = ShadeInputs(labels=np.zeros(P, np.int32), coef=np.zeros((P, 0), np.float32),
                    colour=np.ones((P, 3), np.float32),
                    basis=np.zeros((1, 1, 1), np.float32),
                    radiance=np.ones((1, 3), np.float32), direct=np.zeros((P, 3), np.float32),
                    ridx=np.zeros((P, 1), np.uint16), rval=bits.view(np.float16)[:, None],
                    rscale=np.ones(P, np.float32))
    ind, _ = shade_device(rt, s)
    want = bits.view(np.float16).astype(np.float32)
    np.testing.assert_array_equal(ind, np.repeat(want[:, None], 3, axis=1))


W, H, N = 20, 12, 96
LIGHTS = ["spot:pos=0.1,0.9,0.2:dir=0,-1,-0.2:cone=45:color=5,5,4",
          "point:pos=0.4,0.2,0.6:color=1,1,1.5"]


@pytest.fixture(scope="module")
def pocl():
    rt = get_runtime("pocl")
    yield rt
    rt.close()


def relight_error(rt, path, scene, lights, frames):
    model = DTISession(rt, path, scene=scene, hot_share=2.0)     # no near-light fall-back
    dense = DTISession(rt, path, scene=scene, dense=True)
    num = den = 0.0
    for t in frames:
        a = model.frame(t, lights)["indirect"].astype(np.float64)
        b = dense.frame(t, lights)["indirect"].astype(np.float64)
        num, den = num + np.sum((a - b) ** 2), den + np.sum(b ** 2)
    return float(np.sqrt(num / den))


def test_the_residual_brings_the_run_time_model_to_the_reconstructed_rows(pocl, tmp_path):
    scene = load_scene("cornell-animated")
    lights = [parse_light(x) for x in LIGHTS]
    frames = [0, 12]
    err = {}
    for m in (0, default_coefficients(N), padded_length(N)):
        path = tmp_path / f"r{m}.dti"
        st = precompute_animation(pocl, scene, path,
                                  Settings(frames, W, H, N, explore=0.1, keep_rows=True,
                                           tuning={"t_residual": m, "t_components": 2}),
                                  source="cornell-animated")
        assert st.meta["derived"]["t_residual"] == m
        err[m] = relight_error(pocl, path, scene, lights, frames)
    assert err[padded_length(N)] < 1e-4                           # complete: exact
    assert err[default_coefficients(N)] < 0.7 * err[0], err


def test_a_version_1_file_relights_without_a_residual_and_is_never_resumed(pocl, tmp_path):
    import json

    from pyclrender.animation.storage import DTIFileError, DTIStore
    scene = load_scene("cornell-animated")
    lights = [parse_light(LIGHTS[0])]
    settings = Settings([0], W, H, N, explore=0.1, tuning={"t_residual": 0})
    path = tmp_path / "v.dti"
    precompute_animation(pocl, scene, path, settings, source="cornell-animated")
    want = DTISession(pocl, path, scene=scene).frame(0, lights)["indirect"]
    meta = json.loads((path / "meta.json").read_text())
    meta["version"] = 1                       # as version 1 wrote it: no residual at all
    del meta["derived"]["t_residual"]
    (path / "meta.json").write_text(json.dumps(meta))
    for f in path.glob("r*_00000.npy"):
        f.unlink()
    got = DTISession(pocl, path, scene=scene).frame(0, lights)["indirect"]
    np.testing.assert_array_equal(got, want)
    with pytest.raises(DTIFileError, match="another version"):
        DTIStore.create_or_resume(path, meta["params"])


def test_the_near_light_fall_back_corrects_from_the_model_with_its_residual(pocl, tmp_path):
    """With a full residual the model equals the reconstructed rows at every column, so the
    exact-minus-model columns of the near-light fall-back are exact-minus-rows."""
    scene = load_scene("cornell-animated")
    path = tmp_path / "hot.dti"
    st = precompute_animation(pocl, scene, path,
                              Settings([0], W, H, N, explore=0.08, keep_rows=True,
                                       tuning={"t_residual": padded_length(N)}),
                              source="cornell-animated")
    s = DTISession(pocl, path, scene=scene)
    s.frame(0, [parse_light("point:pos=0.0,0,-0.97:color=1,1,1")])
    assert s.hot_frames == 1
    hot = s._hot[0]
    rows, cols = hot["rows"], sorted(hot["cols"])
    fb = s._frame(0)["fb"]
    G, V = fb.pairs(np.repeat(rows, len(cols)), np.tile(cols, len(rows)))
    exact = (G * V).reshape(len(rows), len(cols)).astype(np.float64)
    stored = st.load("rows_00000.npy")[rows][:, cols].astype(np.float64)
    got = np.stack([hot["cols"][j] for j in cols], axis=1)
    scale = np.abs(exact).max()
    # the residual is stored in half floats over a scale a row (11 significant bits)
    np.testing.assert_allclose(got, exact - stored, atol=1e-4 * scale)
    assert np.abs(exact - stored).max() > 1e-3 * scale      # the fall-back has work to do


def test_half_float_residual_keeps_eleven_bits_of_each_rows_largest(rng):
    val = rng.normal(size=(50, 40)).astype(np.float32) * \
        np.exp(rng.uniform(-20, 5, 50))[:, None].astype(np.float32)       # rows of any size
    val[3] = 0
    half, scale = quantize(val)
    assert half.dtype == np.float16 and scale.dtype == np.float32 and (scale > 0).all()
    back = dequantize(half, scale)
    top = np.abs(val).max(axis=1, keepdims=True)
    assert np.all(np.abs(back - val) <= 2.0 ** -11 * top + 1e-30)
    assert not back[3].any()
    assert np.array_equal(np.abs(back).max(axis=1), top[:, 0])          # the largest exact


def test_a_version_2_file_with_float32_values_relights_as_version_3(pocl, tmp_path):
    import json

    from pyclrender.animation.storage import DTIStore
    scene = load_scene("cornell-animated")
    lights = [parse_light(LIGHTS[0])]
    path = tmp_path / "v.dti"
    precompute_animation(pocl, scene, path, Settings([0], W, H, N, explore=0.1),
                         source="cornell-animated")
    st = DTIStore.open(path)
    assert st.meta["version"] == 3 and st.load("rval_00000.npy").dtype == np.float16
    want = DTISession(pocl, path, scene=scene).frame(0, lights)["indirect"]
    ridx, rval = st.residual(0)
    np.save(path / "rval_00000.npy", rval)                  # as version 2 wrote it
    (path / "rscale_00000.npy").unlink()
    meta = json.loads((path / "meta.json").read_text())
    meta["version"] = 2
    (path / "meta.json").write_text(json.dumps(meta))
    got = DTISession(pocl, path, scene=scene).frame(0, lights)["indirect"]
    np.testing.assert_array_equal(got, want)
