"""The dense transfer, streamed: every entry of every row traced, block by block, and applied to
the gathers' light at once, so the tensor is never held whole. The reference the adaptive
precompute is measured against (same view samples, same gathers)."""
from __future__ import annotations

import numpy as np

from .session import DTISession

DENSE_BLOCK_ROWS = 1024


def dense_indirect(session: DTISession, light_sets: list, t: int) -> tuple:
    """Indirect light (one diffuse bounce) of frame ``t`` from the dense tensor, for each list
    of lights in ``light_sets``: ([(H, W, 3) float32 per set], rays traced)."""
    session.check_frame(t)
    fbuf = session._frame(t)["fb"]
    colour = session.store.load(f"colour_{session.aliases.get(t, t):05d}.npy").astype(np.float64)
    radiance = [fbuf.direct(lights, t, "gather").astype(np.float64) for lights in light_sets]
    P = fbuf.n_views
    out = [np.zeros((P, 3)) for _ in light_sets]
    rows = np.flatnonzero(fbuf.vmat >= 0).astype(np.int32)
    rays = 0
    for b0 in range(0, len(rows), DENSE_BLOCK_ROWS):
        r = rows[b0:b0 + DENSE_BLOCK_ROWS]
        G, V = fbuf.rows(r)
        rays += int(np.count_nonzero(G > 0))
        T = G.astype(np.float64) * V
        for o, B in zip(out, radiance):
            o[r] = colour[r] * (T @ B)
    h, w = session.height, session.width
    return [o.reshape(h, w, 3).astype(np.float32) for o in out], rays
