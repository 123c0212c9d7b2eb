"""SH lighting: env-map projection in the path tracer's lat-long convention, rotation checked
against re-projecting rotated maps, constant environments, bad --env values."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pyclrender.core.sh import sh_eval_numpy
from pyclrender.imageio.latlong import direction_to_uv
from pyclrender.prt.lighting import (constant_lighting, evaluate_lighting, lighting_to_envmap,
                                     parse_environment, project_envmap, rotate_lighting,
                                     rotation_about_y, sh_rotation_matrix, texel_directions)


def test_texel_directions_follow_the_path_tracer_convention():
    d = texel_directions(8, 16)
    uv = direction_to_uv(d)
    assert np.allclose(uv[..., 0], (np.arange(16) + 0.5)[None, :] / 16)
    assert np.allclose(uv[..., 1], (np.arange(8) + 0.5)[:, None] / 8)
    assert d[0, 0, 1] > 0.9  # row 0 is the top of the sky, +y


def test_turning_about_up_equals_projecting_the_rolled_map(rng):
    env = rng.gamma(0.5, 1.0, (32, 64, 3))
    env[5, 17] = 5000.0  # a sun
    k = 11
    coeffs = project_envmap(env, 6)
    turned = rotate_lighting(coeffs, rotation_about_y(360.0 * k / 64))
    rolled = project_envmap(np.roll(env, -k, axis=1), 6)
    assert np.abs(turned - rolled).max() < 1e-9 * np.abs(coeffs).max()


def test_rotation_about_a_tilted_axis_equals_reprojecting_the_rotated_map(rng):
    order = 5
    coeffs = rng.normal(size=(order * order, 3))
    r = Rotation.from_rotvec([0.3, -0.8, 0.5]).as_matrix()
    dirs = texel_directions(256, 512).reshape(-1, 3)
    turned_map = evaluate_lighting(coeffs, dirs @ r).reshape(256, 512, 3)  # f(R^T w)
    reprojected = project_envmap(turned_map, order)
    assert np.abs(rotate_lighting(coeffs, r) - reprojected).max() < 2e-3 * np.abs(coeffs).max()
    # and exactly, pointwise: the rotated expansion is the turned function
    pts = rng.normal(size=(50, 3))
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    assert np.allclose(evaluate_lighting(rotate_lighting(coeffs, r), pts),
                       evaluate_lighting(coeffs, pts @ r), atol=1e-10)


def test_rotation_matrices_are_orthogonal_band_diagonal_and_compose():
    order = 6
    r1 = Rotation.from_rotvec([1.0, 0.2, -0.4]).as_matrix()
    r2 = Rotation.from_rotvec([-0.3, 0.9, 0.1]).as_matrix()
    d1, d2 = sh_rotation_matrix(r1, order), sh_rotation_matrix(r2, order)
    assert np.allclose(d1 @ d1.T, np.eye(order * order), atol=1e-10)
    band = np.array([math.isqrt(i) for i in range(order * order)])
    assert np.allclose(d1[band[:, None] != band[None, :]], 0.0, atol=1e-12)
    assert np.allclose(sh_rotation_matrix(r1 @ r2, order), d1 @ d2, atol=1e-10)


def test_constant_environment():
    c = constant_lighting((0.5, 1.0, 2.0), 4)
    pts = np.eye(3)
    assert np.allclose(evaluate_lighting(c, pts), [[0.5, 1.0, 2.0]] * 3)
    flat = np.broadcast_to(np.array([0.5, 1.0, 2.0]), (64, 128, 3))
    got = project_envmap(flat, 4)
    assert np.allclose(got[0], c[0], rtol=1e-12)  # texel solid angles sum to 4 pi exactly
    assert np.abs(got[1:]).max() < 3e-3  # midpoint rule in theta: O(1/H^2)


def test_band_limited_map_round_trips(rng):
    coeffs = rng.normal(size=(16, 3))
    back = project_envmap(lighting_to_envmap(coeffs, 128, 256), 4)
    assert np.abs(back - coeffs).max() < 2e-3 * np.abs(coeffs).max()


def test_projection_matches_scipy_quadrature_of_a_smooth_map():
    """sum L Y dOmega against an independent dblquad of the same function."""
    from scipy.integrate import dblquad

    def f(d):
        return np.exp(0.8 * d[..., 0] - 0.5 * d[..., 1] ** 2)
    env = np.repeat(f(texel_directions(256, 512))[..., None], 3, axis=2)
    got = project_envmap(env, 3)[:, 0]
    want = []
    for i in range(9):
        def integrand(theta, phi, i=i):
            d = np.array([[np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi),
                           np.cos(theta)]])
            return float(f(d)[0] * sh_eval_numpy(d, 2)[0, i] * np.sin(theta))
        want.append(dblquad(integrand, 0, 2 * np.pi, 0, np.pi, epsabs=1e-7)[0])
    assert np.allclose(got, want, atol=2e-4)


@pytest.mark.parametrize("text,err,match", [
    ("constant:1,2", ValueError, "constant:R,G,B"), ("constant:a,b,c", ValueError, "constant"),
    ("constant:-1,0,0", ValueError, "non-negative"), ("sky.png", ValueError, ".exr or .hdr"),
    ("missing.hdr", FileNotFoundError, "not found"),
])
def test_bad_environment_is_refused(tmp_path, text, err, match):
    with pytest.raises(err, match=match):
        parse_environment(str(tmp_path / text) if "." in text and "constant" not in text
                          else text, 3)


def test_rotation_must_be_proper():
    with pytest.raises(ValueError, match="rotation"):
        sh_rotation_matrix(np.diag([1.0, 1.0, -1.0]), 3)
