"""Philox4x32-10: known answers, numpy agreement, independence of batch and work-group size."""
import numpy as np
import pytest

from pyclrender.core.rng import (known_answer_arrays, philox4x32_10_numpy, philox_device,
                                 u01_numpy, uniform_device, uniform_numpy)


def test_numpy_reference_matches_random123_known_answers():
    ctr, key, expected = known_answer_arrays()
    np.testing.assert_array_equal(philox4x32_10_numpy(ctr, key), expected)


def test_kernel_matches_known_answers(rt):
    ctr, key, expected = known_answer_arrays()
    np.testing.assert_array_equal(philox_device(rt, ctr, key), expected)


def test_kernel_matches_numpy_on_random_counters(rt, rng):
    n = 64 if rt.oclgrind else 4096
    ctr = rng.integers(0, 2 ** 32, size=(n, 4), dtype=np.uint64).astype(np.uint32)
    key = rng.integers(0, 2 ** 32, size=(n, 2), dtype=np.uint64).astype(np.uint32)
    np.testing.assert_array_equal(philox_device(rt, ctr, key), philox4x32_10_numpy(ctr, key))


def test_uniform_streams_match_numpy(rt):
    n_ids = 8 if rt.oclgrind else 500
    got = uniform_device(rt, 12345678901, 17, n_ids, 5, 9)
    want = uniform_numpy(12345678901, np.arange(17, 17 + n_ids), 5, 9)
    np.testing.assert_array_equal(got, want)


def test_uniforms_in_unit_interval_with_24_bits():
    u = u01_numpy(np.array([0, 255, 256, 2 ** 32 - 1], dtype=np.uint64).astype(np.uint32))
    assert u[0] == 0.0 and u[1] == 0.0
    assert u[2] == np.float32(2.0 ** -24)
    assert u[3] < 1.0 and u[3] == np.float32(1 - 2.0 ** -24)


@pytest.mark.parametrize("local_size", [1, 8])
def test_identical_for_batch_and_work_group_sizes(rt, local_size):
    n_ids = 24 if rt.oclgrind else 600
    whole = uniform_device(rt, 99, 0, n_ids, 3, 5, local_size=local_size)
    first = uniform_device(rt, 99, 0, n_ids // 3, 3, 5, local_size=4)
    rest = uniform_device(rt, 99, n_ids // 3, n_ids - n_ids // 3, 3, 5)
    np.testing.assert_array_equal(whole, np.concatenate([first, rest]))


def test_empty_batch_is_noop(rt):
    assert uniform_device(rt, 1, 0, 0, 4, 4).shape == (0, 4, 4)
    assert philox_device(rt, np.zeros((0, 4)), np.zeros((0, 2))).shape == (0, 4)


def test_streams_are_uncorrelated_and_uniform():
    u = uniform_numpy(5, np.arange(2000), 8, 4).reshape(-1)
    assert abs(u.mean() - 0.5) < 0.005
    assert abs(u.var() - 1 / 12) < 0.003
    a = uniform_numpy(5, np.arange(2000), 1, 1).ravel()
    b = uniform_numpy(5, np.arange(1, 2001), 1, 1).ravel()
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.1


def test_seed_out_of_range_is_refused():
    with pytest.raises(ValueError, match="seed"):
        uniform_numpy(-1, np.arange(3), 1, 1)
