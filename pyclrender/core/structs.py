"""Host/device struct agreement: the device's sizeof and field offsets of a C struct, read back.

Structs are declared once in a kernel header and mirrored by a numpy structured dtype; a test (and
selfcheck) compares the two with :func:`layout_mismatches` so a padding difference cannot slip by.
"""
from __future__ import annotations

import numpy as np
import pyopencl as cl

from ..device import Runtime, build_source


def device_layout(rt: Runtime, header: str, c_type: str, fields: list) -> tuple:
    """(sizeof(c_type), {field: offset}) as the device compiles ``header``."""
    lines = [f'#include "{header}"',
             f"__kernel void struct_layout(__global {c_type} *p, __global uint *out) {{",
             "    if (get_global_id(0) != 0) return;",
             f"    out[0] = (uint)sizeof({c_type});"]
    for i, f in enumerate(fields):
        lines.append(f"    out[{i + 1}] = (uint)((__global char *)&p->{f} - (__global char *)p);")
    lines.append("}")
    prg = build_source(rt.ctx, rt.device, "\n".join(lines), f"layout probe of {c_type} in {header}")
    out = np.zeros(len(fields) + 1, dtype=np.uint32)
    mf = cl.mem_flags
    d_p = cl.Buffer(rt.ctx, mf.READ_WRITE, 4096)
    d_o = cl.Buffer(rt.ctx, mf.WRITE_ONLY, out.nbytes)
    prg.struct_layout(rt.queue, (1,), None, d_p, d_o)
    cl.enqueue_copy(rt.queue, out, d_o)
    return int(out[0]), {f: int(o) for f, o in zip(fields, out[1:])}


def layout_mismatches(rt: Runtime, header: str, c_type: str, dtype: np.dtype) -> list:
    """Differences between the numpy dtype and the device's layout; empty when they agree."""
    dtype = np.dtype(dtype)
    fields = list(dtype.names)
    size, offsets = device_layout(rt, header, c_type, fields)
    problems = []
    if size != dtype.itemsize:
        problems.append(f"sizeof({c_type}) is {size} on the device, {dtype.itemsize} on the host")
    for f in fields:
        if offsets[f] != dtype.fields[f][1]:
            problems.append(f"{c_type}.{f} at offset {offsets[f]} on the device, "
                            f"{dtype.fields[f][1]} on the host")
    return problems
