"""Orthonormal frames (kernels/frame.h, Duff et al. 2017): numpy mirror, kernel on every device."""
import numpy as np
import pytest

from pyclrender.core.frame import (frame_device, frame_numpy, hard_normals, orthonormality_error,
                                   to_local_numpy, to_world_numpy)


def test_numpy_frames_are_orthonormal_and_right_handed(rng):
    normals = hard_normals(rng, 20000)
    basis = frame_numpy(normals)
    assert orthonormality_error(basis) < 1e-12
    np.testing.assert_array_equal(basis[:, 2], normals)
    np.testing.assert_allclose(np.cross(basis[:, 0], basis[:, 1]), normals, atol=1e-12)


def test_numpy_frames_at_the_poles_are_the_expected_axes():
    north, south = frame_numpy(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    np.testing.assert_array_equal(north, np.eye(3))
    np.testing.assert_array_equal(south, [[1, 0, 0], [0, -1, 0], [0, 0, -1]])


def test_numpy_frames_are_continuous_near_the_poles():
    # approaching each pole, the frame tends to the pole's own frame (no flip inside a hemisphere)
    for z in (1.0, -1.0):
        pole = frame_numpy(np.array([0.0, 0.0, z]))
        for e in (1e-4, 1e-6):
            n = np.array([e, -e, z])
            near = frame_numpy(n / np.linalg.norm(n))
            assert np.max(np.abs(near - pole)) < 10 * e


def test_to_local_and_to_world_are_inverse(rng):
    normals = hard_normals(rng, 1000)
    basis = frame_numpy(normals)
    v = rng.normal(size=normals.shape)
    np.testing.assert_allclose(to_world_numpy(basis, to_local_numpy(basis, v)), v, atol=1e-12)
    np.testing.assert_allclose(to_local_numpy(basis, normals),
                               np.tile([0.0, 0.0, 1.0], (len(v), 1)), atol=1e-12)
    # lengths and dot products are kept
    np.testing.assert_allclose(np.linalg.norm(to_local_numpy(basis, v), axis=1),
                               np.linalg.norm(v, axis=1), rtol=1e-12)


def test_kernel_frames_orthonormal_to_1e6_and_match_numpy(rt, rng):
    normals = hard_normals(rng, 100 if rt.oclgrind else 20000).astype(np.float32)
    basis, _, _ = frame_device(rt, normals)
    assert orthonormality_error(basis) < 1e-6
    np.testing.assert_allclose(basis, frame_numpy(normals), atol=1e-6)
    np.testing.assert_allclose(np.cross(basis[:, 0], basis[:, 1]), normals, atol=1e-6)


def test_kernel_local_and_world_match_numpy(rt, rng):
    normals = hard_normals(rng, 50 if rt.oclgrind else 5000).astype(np.float32)
    v = rng.normal(size=normals.shape).astype(np.float32)
    basis, local, world = frame_device(rt, normals, v)
    ref = frame_numpy(normals)
    np.testing.assert_allclose(local, to_local_numpy(ref, v), atol=1e-5)
    np.testing.assert_allclose(world, to_world_numpy(ref, v), atol=1e-5)


@pytest.mark.parametrize("local_size", [1, 8])
def test_kernel_frames_independent_of_batch_and_work_group(rt, rng, local_size):
    normals = hard_normals(rng, 40 if rt.oclgrind else 1000).astype(np.float32)
    whole = frame_device(rt, normals, local_size=local_size)[0]
    parts = [frame_device(rt, normals[:17])[0], frame_device(rt, normals[17:], local_size=4)[0]]
    np.testing.assert_array_equal(whole, np.concatenate(parts))


def test_kernel_empty_batch_is_noop(rt):
    basis, local, world = frame_device(rt, np.zeros((0, 3)))
    assert basis.shape == (0, 3, 3) and local.shape == (0, 3) and world.shape == (0, 3)


def test_non_unit_normals_are_refused():
    with pytest.raises(ValueError, match="normals"):
        frame_numpy(np.array([[0.0, 0.0, 2.0]]))
    with pytest.raises(ValueError, match="normals"):
        frame_numpy(np.array([0.0, 1.0]))
