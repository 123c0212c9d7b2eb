"""Host/device agreement of the BVH node struct (kernels/bvh.h vs NODE_DTYPE) on every device."""
from pyclrender.accel.bvh import NODE_DTYPE
from pyclrender.core.structs import layout_mismatches


def test_bvh_node_layout_matches_numpy_dtype(rt):
    assert NODE_DTYPE.itemsize == 32
    assert layout_mismatches(rt, "bvh.h", "bvh_node_t", NODE_DTYPE) == []
