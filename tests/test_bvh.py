"""BVH build: structural invariants, degenerate input, the depth bound, SAH behaviour, speed."""
import time
from pathlib import Path

import numpy as np
import pytest

from pyclrender.accel.bvh import NODE_DTYPE, STACK_SIZE, build_bvh, triangle_soup
from pyclrender.accel.device_bvh import random_soup

MESHES = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "meshes"


def check_invariants(bvh, tris, leaf_size, max_depth=STACK_SIZE - 1):
    """Assert every structural promise of the flattened tree; returns the leaves' depths."""
    nodes = bvh.nodes
    n = len(nodes)
    assert nodes.dtype == NODE_DTYPE
    # Triangles: a permutation of the input, leaf-ordered vertices equal to the originals.
    assert sorted(bvh.tri_ids.tolist()) == list(range(len(tris)))
    np.testing.assert_array_equal(bvh.tri_verts, tris[bvh.tri_ids])
    covered = np.zeros(len(tris), int)
    depth = np.zeros(n, int)
    seen = np.zeros(n, int)
    seen[0] = 1
    for i in range(n):                                   # depth-first: parents come first
        nd = nodes[i]
        assert seen[i] == 1, f"node {i} reached {seen[i]} times"
        if nd["count"] > 0:
            a, b = nd["offset"], nd["offset"] + nd["count"]
            assert 0 <= a < b <= len(tris)
            covered[a:b] += 1
            box = bvh.tri_verts[a:b].reshape(-1, 3)
            assert np.all(box.min(axis=0) >= nd["bmin"]) and np.all(box.max(axis=0) <= nd["bmax"])
            assert nd["count"] <= leaf_size or depth[i] == max_depth, f"leaf {i} too large"
        else:
            left, right = i + 1, nd["offset"]
            assert i < left < right < n
            for c in (left, right):
                seen[c] += 1
                depth[c] = depth[i] + 1
                assert np.all(nodes[c]["bmin"] >= nd["bmin"])
                assert np.all(nodes[c]["bmax"] <= nd["bmax"])
    assert np.all(covered == 1), "every triangle in exactly one leaf"
    leaf_depths = depth[nodes["count"] > 0]
    assert leaf_depths.max() == bvh.depth <= max_depth
    return leaf_depths


@pytest.mark.parametrize("leaf_size", [1, 4])
def test_random_soup_invariants(rng, leaf_size):
    tris = random_soup(rng, 700)
    bvh = build_bvh(tris, leaf_size=leaf_size)
    check_invariants(bvh, tris, leaf_size)
    leaves = bvh.nodes["count"] > 0
    assert bvh.nodes["count"][leaves].max() <= leaf_size
    assert len(bvh.nodes) == 2 * leaves.sum() - 1


@pytest.mark.parametrize("case", ["identical", "single", "collinear", "concentric", "flat"])
def test_degenerate_input_terminates(case):
    base = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    if case == "identical":           # all centroids equal, all boxes equal
        tris = np.repeat(base[None], 1000, axis=0)
    elif case == "single":
        tris = base[None]
    elif case == "collinear":         # zero-area triangles on one line, flat boxes
        x = np.linspace(0, 1, 300 * 3, dtype=np.float32).reshape(300, 3)
        tris = np.stack([x, 2 * x, -x], axis=-1)
    elif case == "concentric":        # one centroid, nested boxes of different sizes
        s = np.linspace(0.1, 1, 257, dtype=np.float32)[:, None, None]
        tris = (base - base.mean(axis=0)) * s
    else:                             # every triangle in the plane z = 0
        tris = random_soup(np.random.default_rng(1), 500)
        tris[..., 2] = 0
    bvh = build_bvh(tris, leaf_size=4)
    check_invariants(bvh, tris, 4)
    if case == "identical":           # split at the middle of the range: a balanced tree
        assert bvh.depth <= int(np.ceil(np.log2(1000 / 4))) + 1


def test_depth_limit_makes_larger_leaves():
    tris = np.repeat(np.eye(3, dtype=np.float32)[None], 400, axis=0)
    bvh = build_bvh(tris, leaf_size=1, max_depth=3)
    check_invariants(bvh, tris, 1, max_depth=3)
    assert bvh.depth == 3
    assert bvh.nodes["count"].max() == 50               # 400 over 2**3 leaves


def test_sah_separates_two_clusters(rng):
    # Two tight clusters far apart along x, unequal in size (a median split would cut one of
    # them): the root's children must be exactly the two clusters.
    a = random_soup(rng, 300, size=0.05) * 0.1
    b = random_soup(rng, 100, size=0.05) * 0.1 + np.float32([5, 0, 0])
    tris = np.concatenate([a, b])
    bvh = build_bvh(tris)
    root = bvh.nodes[0]
    left, right = bvh.nodes[1], bvh.nodes[root["offset"]]
    n_left = _leaf_triangles(bvh, 1)
    n_right = _leaf_triangles(bvh, int(root["offset"]))
    assert sorted([len(n_left), len(n_right)]) == [100, 300]
    assert set(n_left) | set(n_right) == set(range(400))
    assert left["bmax"][0] < right["bmin"][0] or right["bmax"][0] < left["bmin"][0]


def _leaf_triangles(bvh, node):
    """Original triangle ids under a node (depth-first, iterative)."""
    out, stack = [], [node]
    while stack:
        i = stack.pop()
        nd = bvh.nodes[i]
        if nd["count"] > 0:
            out.extend(bvh.tri_ids[nd["offset"]:nd["offset"] + nd["count"]].tolist())
        else:
            stack += [i + 1, int(nd["offset"])]
    return out


def test_empty_mesh_builds_empty_tree():
    bvh = build_bvh(np.zeros((0, 3, 3), np.float32))
    assert len(bvh.nodes) == 0 and bvh.n_tris == 0


@pytest.mark.parametrize("kwargs, match", [
    ({"tris": np.zeros((4, 3))}, "tris"),
    ({"tris": np.full((2, 3, 3), np.nan)}, "NaN"),
    ({"leaf_size": 0}, "leaf_size"),
    ({"n_bins": 1}, "n_bins"),
    ({"max_depth": STACK_SIZE}, "max_depth"),
])
def test_bad_arguments_are_refused(kwargs, match):
    args = {"tris": random_soup(np.random.default_rng(0), 10)}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        build_bvh(**args)


def test_triangle_soup_checks_indices():
    with pytest.raises(ValueError, match="faces"):
        triangle_soup(np.zeros((3, 3)), np.array([[0, 1, 3]]))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["horse.ply", "stanford-bunny.obj"])
def test_scanned_mesh_builds_in_seconds(name):
    path = MESHES / name
    if not path.is_file():
        pytest.skip(f"shared mesh {name} absent (expected in ../shared/data/meshes)")
    from pyclrender.accel.raybench import load_triangles
    tris = load_triangles(path)
    t0 = time.perf_counter()
    bvh = build_bvh(tris)
    seconds = time.perf_counter() - t0
    print(f"{name}: {len(tris)} triangles, {len(bvh.nodes)} nodes, depth {bvh.depth}, "
          f"built in {seconds:.2f} s")
    check_invariants(bvh, tris, 4)
    assert seconds < 15, f"build of {name} took {seconds:.1f} s"
