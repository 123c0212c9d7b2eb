"""Interactive relighting: a session opened once per transfer and camera, then ``frame(lighting)``
many times (kernels/relight.cl); it serves ``pyclrender relight``, ``bench relight`` and the
viewer."""
from .session import Frame, RelightSession, open_session

__all__ = ["Frame", "RelightSession", "open_session"]
