"""kernels/dti_reconstruct.cl (and dti_chosen in kernels/dti.cl) against their numpy references
on every device: the choice of entries, their shadow rays, the subspace fit with its held-out
check, the row moves, and the run-time projection. Bounds: chosen columns may differ from the
float64 reference only where a sampling target is within float32 rounding of a boundary (at most
1 % of them here); given the same entries, rows agree to 2e-4 and coefficients to 1e-4
relative.

Each kernel reads inputs uploaded from the host, not the previous kernel's output buffers: in
long runs Oclgrind flags reads of buffers an earlier kernel wrote in full as uninitialised,
depending on what ran before in the process (seen here and in CI on dti_shade; a re-upload of
the same bytes silences it), and the chain itself is tested by the pipeline tests."""
import numpy as np
import pyopencl as cl

from pyclrender.animation.entries import FrameBuffers
from pyclrender.animation.reconstruct import leverage
from pyclrender.animation.rows_device import (RowKernels, choose_numpy, fit_numpy,
                                              project_numpy, read)
from pyclrender.animation.samples import gather_frame, gather_samples, view_samples
from pyclrender.scene import load_scene


def setup(rt, rng):
    w, h, n = (8, 5, 24) if rt.oclgrind else (24, 14, 96)
    scene = load_scene("cornell-animated", width=w, height=h, sphere_subdivisions=1)
    g = gather_samples(scene, n, seed=3)
    f = scene.at_frame(7)
    fb = FrameBuffers(rt, f, view_samples(rt, f), gather_frame(f, scene, g))
    rows = np.flatnonzero(fb.vmat >= 0)
    C, k = 3, 3
    comps = np.linalg.qr(rng.normal(size=(C, n, k)))[0].transpose(0, 2, 1).astype(np.float32)
    comps[2, :, : n // 2] = 0                                 # a cluster with skewed leverage
    comps[2] = np.linalg.qr(comps[2].T)[0].T
    E = 20
    vexp = (rng.uniform(size=(E, n)) < 0.6).astype(np.uint8)
    return fb, rows, comps, vexp, n


def up(rt, a):
    return cl.Buffer(rt.ctx, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
                     hostbuf=np.ascontiguousarray(a))


def test_choice_trace_fit_and_projection_equal_numpy(rt, rng):
    fb, rows, comps, vexp, N = setup(rt, rng)
    B = len(rows)
    s, h, mix = 9, 6, 0.5
    lev = leverage(comps).astype(np.float32)
    lab = rng.integers(0, len(comps), B).astype(np.int32)
    off1, off2 = rng.uniform(size=B).astype(np.float32), rng.uniform(size=B).astype(np.float32)
    rk = RowKernels(rt, vexp, comps, lev)
    d_rows, d_g = fb.rows_g_device(rows)
    G = read(rt, d_g, (B, N), np.float32)
    d_rows, d_g = up(rt, rows.astype(np.int32)), up(rt, G)
    ch = rk.choose(d_g, lab, off1, off2, s, h, mix)
    got = {"cols": read(rt, ch["cols"], (B, s + h), np.int32),
           "use": read(rt, ch["use"], (B, s + h), np.uint8).astype(bool),
           "W": read(rt, ch["W"], (B, s), np.float32),
           "live": read(rt, ch["live"], B, np.int32)}
    ref = choose_numpy(G, lev[lab], off1, off2, s, h, mix)
    np.testing.assert_array_equal(got["live"], ref["live"])
    same = got["cols"] == ref["cols"]
    assert same.mean() >= 0.99
    assert ((got["use"] == ref["use"]) | ~same).all()
    both = same[:, :s] & ref["use"][:, :s]
    np.testing.assert_allclose(got["W"][both], ref["W"][both], rtol=1e-4)
    assert got["use"][:, :s].sum() > 0.5 * B * s and got["use"][:, s:].any()
    # computed and held-out entries never coincide; entries only where G > 0 (or a dead row)
    for b in range(B):
        c, u = got["cols"][b], got["use"][b]
        assert not set(c[s:][u[s:]]) & set(c[:s])
    ch = {"cols": up(rt, got["cols"]), "use": up(rt, got["use"].astype(np.uint8)),
          "W": up(rt, got["W"]), "lab": up(rt, lab)}
    d_v = fb.chosen_device(d_rows, B, s + h, ch["cols"], ch["use"])
    vals = read(rt, d_v, (B, s + h), np.uint8)
    d_v = up(rt, vals)
    # the fit, given the kernel's entries and weights
    nbr = rng.integers(0, len(vexp), (B, 4)).astype(np.int32)
    nbw = rng.uniform(0.1, 1, (B, 4))
    nbw = (nbw / nbw.sum(1, keepdims=True)).astype(np.float32)
    ridge = 0.03 / N
    d_x, err = rk.fit(d_g, nbr, nbw, ch, d_v, B, s, h, ridge)
    x = read(rt, d_x, (B, N), np.float32)
    xr, er = fit_numpy(G, vexp, nbr, nbw, lab, comps, got["cols"], got["use"], vals, got["W"],
                       s, ridge)
    np.testing.assert_allclose(x, xr, atol=2e-4)
    np.testing.assert_allclose(err, er, atol=2e-4)
    assert 0 < x.mean() < 1 and (er > 0).any()
    # without the refit to the held-out entries: the same check, other rows
    d_x0, err0 = rk.fit(d_g, nbr, nbw, ch, d_v, B, s, h, ridge, refit=False)
    x0 = read(rt, d_x0, (B, N), np.float32)
    xr0, er0 = fit_numpy(G, vexp, nbr, nbw, lab, comps, got["cols"], got["use"], vals,
                         got["W"], s, ridge, refit=False)
    np.testing.assert_allclose(x0, xr0, atol=2e-4)
    np.testing.assert_allclose(err0, err, atol=2e-4)
    assert np.abs(x0 - x).max() > 1e-2
    # row moves: explored / fallen-back rows in, T rows out
    at = np.arange(0, B, 3).astype(np.int32)
    V = (rng.uniform(size=(len(at), N)) < 0.5).astype(np.uint8)
    d_x = up(rt, x.copy())
    rk.put(d_x, at, V)
    x[at] = V
    np.testing.assert_array_equal(read(rt, d_x, (B, N), np.float32), x)
    d_x = up(rt, x)
    sel = np.arange(1, B, 4).astype(np.int32)
    np.testing.assert_array_equal(rk.take(d_g, d_x, sel), G[sel] * x[sel])
    # run-time projection: the better of two candidates
    Ct, K = 5, 4
    T = G * x
    scale = float(np.abs(T).mean())
    tb = np.concatenate([scale * rng.uniform(size=(Ct, 1, N)),
                         np.linalg.qr(rng.normal(size=(Ct, N, K)))[0].transpose(0, 2, 1)],
                        axis=1).astype(np.float32)
    cand = rng.integers(0, Ct, (B, 2)).astype(np.int32)
    cand[::7, 1] = cand[::7, 0]                               # both candidates the same
    rk_t = RowKernels(rt, vexp, comps, lev, tbasis=tb)
    labels, coef = rk_t.project(d_g, d_x, cand)
    lr, cr = project_numpy(T, tb, cand)
    agree = labels == lr
    assert agree.mean() >= 0.99
    np.testing.assert_allclose(coef[agree], cr[agree], rtol=1e-4, atol=1e-4 * scale)
    assert ((labels == cand[:, 0]) | (labels == cand[:, 1])).all()
    # and the best of four (repeats included), as the precompute asks for t_candidates of them
    cand4 = rng.integers(0, Ct, (B, 4)).astype(np.int32)
    cand4[::5, 2] = cand4[::5, 0]
    labels4, coef4 = rk_t.project(d_g, d_x, cand4)
    lr4, cr4 = project_numpy(T, tb, cand4)
    agree4 = labels4 == lr4
    assert agree4.mean() >= 0.99
    np.testing.assert_allclose(coef4[agree4], cr4[agree4], rtol=1e-4, atol=1e-4 * scale)
    assert (labels4[:, None] == cand4).any(axis=1).all()
    r = T.astype(np.float64) - tb[labels4, 0]                 # no candidate fits better
    a = np.einsum("bkn,bn->bk", tb[labels4, 1:].astype(np.float64), r)
    err4 = np.sum(r * r, 1) - np.sum(a * a, 1)
    for c in cand4.T:
        rc = T.astype(np.float64) - tb[c, 0]
        ac = np.einsum("bkn,bn->bk", tb[c, 1:].astype(np.float64), rc)
        assert np.all(err4 <= np.sum(rc * rc, 1) - np.sum(ac * ac, 1) + 1e-3 * scale ** 2 * N)
    # Last, as they make and release buffers of their own: Oclgrind then flags later kernels'
    # reads of buffers made earlier and fully written as uninitialised (a false report of its
    # checker; re-uploading the same bytes silences it). The chosen entries' shadow rays equal
    # scattered pairs, and G equals full rows'.
    rr = np.repeat(rows, s + h).reshape(B, s + h)
    _, Vp = fb.pairs(rr[got["use"]], got["cols"][got["use"]])
    np.testing.assert_array_equal(vals[got["use"]], Vp)
    assert not vals[~got["use"]].any()
    np.testing.assert_array_equal(G, fb.rows(rows, trace=False)[0])
