"""kernels/shrc.cl: SHRC's per-pixel f_lm tables on the device against the numpy quadrature
(lobe_sh_tables), on every device."""
import numpy as np

from pyclrender.cache.sdrc_lobe import glossy_pixels
from pyclrender.cache.shrc import lobe_sh_tables, lobe_sh_tables_device
from pyclrender.integrators.device_scene import DeviceScene
from pyclrender.integrators.glossy import compute_gbuffer
from pyclrender.scene import load_scene


def test_lobe_tables_kernel_equals_the_numpy_quadrature(rt):
    w, lmax, n_quad = (12, 2, 16) if rt.oclgrind else (48, 8, 144)
    scene = load_scene("gloss-ladder").with_resolution(w, w // 2)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    px = np.flatnonzero(glossy_pixels(scene.material_records(), g))
    assert len(px) > 3
    want = lobe_sh_tables(scene.material_records(), g, px, lmax, n_quad)
    got = lobe_sh_tables_device(ds, g, px, lmax, n_quad)
    assert got.shape == want.shape == (len(px), (lmax + 1) ** 2, 3)
    scale = np.abs(want).max(axis=(1, 2), keepdims=True) + 1e-6
    err = np.abs(got - want) / scale  # fp32 sums of n_quad terms (measured: 2e-6)
    assert err.max() < 1e-4, err.max()
    assert len(lobe_sh_tables_device(ds, g, px[:0], lmax, n_quad)) == 0
    # per-pixel orders: the bands up to each pixel's order as before, zeros above
    orders = np.arange(len(px)) % (lmax + 1)
    part = lobe_sh_tables_device(ds, g, px, lmax, n_quad, orders)
    band = np.arange((lmax + 1) ** 2)[None, :] < ((orders + 1) ** 2)[:, None]
    np.testing.assert_array_equal(part[~band], 0)
    np.testing.assert_allclose(part[band], got[band], rtol=1e-5, atol=1e-7)
    # a pixel without a glossy lobe gets zeros
    diffuse = np.flatnonzero(~glossy_pixels(scene.material_records(), g) & g.hit)[:2]
    assert np.all(lobe_sh_tables_device(ds, g, diffuse, lmax, n_quad) == 0)
