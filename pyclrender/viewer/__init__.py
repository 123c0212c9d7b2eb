"""A live relighting viewer in the browser: a local aiohttp server, one page, frames streamed
over a WebSocket from a :class:`~pyclrender.relight.session.RelightSession`."""
from .server import Viewer, serve

__all__ = ["Viewer", "serve"]
