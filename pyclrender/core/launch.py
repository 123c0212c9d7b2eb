"""Launch geometry: global sizes rounded up to the work-group size, work-group sizes from limits."""
from __future__ import annotations

from typing import Optional

import pyopencl as cl


def local_size_for(rt, kernel, requested: Optional[int] = None) -> Optional[tuple]:
    """A 1-D work-group size: the requested one (checked against the kernel's limit), else None
    to let the driver choose. Kernels guard ``gid >= n`` so any size is correct."""
    if requested is None:
        return None
    limit = kernel.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, rt.device)
    if requested < 1 or requested > limit:
        raise ValueError(f"work-group size {requested} outside 1..{limit} on {rt.name}")
    return (int(requested),)


def global_size(n: int, local: Optional[tuple]) -> int:
    """n rounded up to a multiple of the work-group size (OpenCL 1.2 needs an exact multiple)."""
    if local is None:
        return int(n)
    g = local[0]
    return int((n + g - 1) // g * g)
