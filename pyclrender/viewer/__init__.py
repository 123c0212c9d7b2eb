"""Live relighting viewers in the browser: a local aiohttp server, one page, frames streamed
over a WebSocket from a :class:`~pyclrender.relight.session.RelightSession` (PRT transfer) or a
:class:`~pyclrender.animation.session.DTISession` (an animation's NAME.dti)."""
from .dti import AnimationViewer
from .server import FrameServer, Viewer, serve

__all__ = ["AnimationViewer", "FrameServer", "Viewer", "serve"]
