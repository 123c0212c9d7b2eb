"""The viewer's web server (aiohttp): one page, its script, and a WebSocket that streams frames.

:class:`FrameServer` is what the viewers share (the PRT viewer here, :class:`Viewer`; the
animation viewer in :mod:`pyclrender.viewer.dti`); what follows holds for both.

Serving is closed by construction: the page and its script are read from the package at start-up
and served from memory under two fixed routes; no route maps a URL to the file system, so no
other file is readable through the server, whatever the path. A WebSocket whose Origin is
another site is refused (a page elsewhere must not drive the viewer).

Every connection (browser tab) has its own view: environment, rotation, exposure, orbit. Frames
are made one at a time by a single worker thread that owns the :class:`RelightSession` (an
OpenCL queue is not for several threads); the session's camera follows whichever tab is drawn,
so tabs with different orbits each pay a camera move when their turn comes. A tab's changes
that arrive while its frame is being made are merged, and the newest state is drawn next, so a
dragged slider never builds a queue. A malformed message gets an error message back; it never
ends the connection or the server.
"""
from __future__ import annotations

import abc
import asyncio
import io
import json
import logging
import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from importlib import resources
from typing import Optional, Sequence
from urllib.parse import urlsplit

import numpy as np
from aiohttp import WSMsgType, web

from ..relight.orbit import orbit
from ..relight.session import RelightSession

log = logging.getLogger("pyclrender.viewer")

MAX_MESSAGE = 4096         # bytes: a control message is a few dozen
JPEG_QUALITY = 90
LIMITS = {"rotation": (-1e6, 1e6), "exposure": (-20.0, 20.0), "yaw": (-1e6, 1e6),
          "pitch": (-89.0, 89.0), "zoom": (0.1, 10.0)}


class BadMessage(ValueError):
    """A client message that cannot be applied; answered with an error, nothing else changes."""


@dataclass
class ViewState:
    env: int = 0
    rotation: float = 0.0
    exposure: float = 0.0
    yaw: float = 0.0
    pitch: float = 0.0
    zoom: float = 1.0
    id: int = 0            # the client's counter of its last applied change (echoed in frames)

    def apply(self, msg: dict, n_envs: int) -> None:
        """Apply a ``{"type": "set", ...}`` message, all fields checked before any is set."""
        if not isinstance(msg, dict) or msg.get("type") != "set":
            raise BadMessage('expected a JSON object {"type": "set", ...}')
        changes = {}
        for key, value in msg.items():
            if key == "type":
                continue
            if key == "id":
                if not isinstance(value, int) or isinstance(value, bool):
                    raise BadMessage(f"id must be an integer, got {value!r}")
                changes[key] = value
            elif key == "env":
                if not isinstance(value, int) or isinstance(value, bool) or \
                        not 0 <= value < n_envs:
                    raise BadMessage(f"env must be an integer in 0..{n_envs - 1}, got {value!r}")
                changes[key] = value
            elif key in LIMITS:
                lo, hi = LIMITS[key]
                if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                        not math.isfinite(value) or not lo <= value <= hi:
                    raise BadMessage(f"{key} must be a number in [{lo:g}, {hi:g}], got {value!r}")
                changes[key] = float(value)
            else:
                raise BadMessage(f"unknown field {key!r}; expected env, rotation, exposure, "
                                 "yaw, pitch, zoom, id")
        for key, value in changes.items():
            setattr(self, key, value)


def _asset(name: str) -> bytes:
    return resources.files("pyclrender.viewer").joinpath("static", name).read_bytes()


class FrameServer(abc.ABC):
    """What every viewer page shares: the closed asset routes, the WebSocket (Origin checked), a
    single worker thread that makes the frames, and a tab's changes merged while its frame is made.
    Subclasses say what a tab's state is (:meth:`new_state`, :meth:`apply`, :meth:`snapshot`),
    what a connection is told first (:meth:`hello`) and how a frame is made (:meth:`render`:
    JPEG bytes and a JSON message)."""

    max_message = MAX_MESSAGE

    def __init__(self, assets: dict):
        self.executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="relight")
        self.assets = assets
        self.connections = 0
        self.frames = 0

    @abc.abstractmethod
    def hello(self) -> dict:
        """See the class docstring."""

    @abc.abstractmethod
    def new_state(self):
        """See the class docstring."""

    @abc.abstractmethod
    def apply(self, state, data) -> None:
        """Apply a client message to ``state`` or raise BadMessage (changing nothing)."""

    @abc.abstractmethod
    def snapshot(self, state):
        """See the class docstring."""

    @abc.abstractmethod
    def render(self, state) -> tuple:
        """See the class docstring."""

    def routes(self, app: web.Application) -> None:
        """Extra routes of a subclass."""

    # -- HTTP --------------------------------------------------------------------------------
    async def asset(self, request: web.Request) -> web.Response:
        body, ctype = self.assets[request.path]
        return web.Response(body=body, content_type=ctype, headers={
            "Cache-Control": "no-store", "X-Content-Type-Options": "nosniff",
            "Content-Security-Policy": "default-src 'self'; "
                                       "style-src 'self' 'unsafe-inline'"})

    @staticmethod
    def check_origin(request: web.Request) -> None:
        origin = request.headers.get("Origin")
        if origin is not None and urlsplit(origin).netloc != request.host:
            raise web.HTTPForbidden(text=f"request from another origin ({origin}) refused")

    async def websocket(self, request: web.Request) -> web.StreamResponse:
        self.check_origin(request)
        ws = web.WebSocketResponse(max_msg_size=self.max_message, heartbeat=30.0)
        await ws.prepare(request)
        self.connections += 1
        state = self.new_state()
        dirty = asyncio.Event()
        dirty.set()
        await ws.send_json(self.hello())
        drawer = asyncio.create_task(self._draw(ws, state, dirty))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    try:
                        try:
                            data = json.loads(msg.data)
                        except ValueError as exc:
                            raise BadMessage(f"not JSON ({exc})") from None
                        self.apply(state, data)
                        dirty.set()
                    except BadMessage as exc:
                        await ws.send_json({"type": "error", "message": str(exc)})
                elif msg.type == WSMsgType.BINARY:
                    await ws.send_json({"type": "error", "message": "binary messages are not "
                                        "understood; send JSON text"})
                elif msg.type == WSMsgType.ERROR:
                    break
        finally:
            drawer.cancel()
            self.connections -= 1
        return ws

    async def _draw(self, ws: web.WebSocketResponse, state, dirty: asyncio.Event) -> None:
        loop = asyncio.get_running_loop()
        while not ws.closed:
            await dirty.wait()
            dirty.clear()
            snapshot = self.snapshot(state)
            try:
                jpeg, meta = await loop.run_in_executor(self.executor, self.render, snapshot)
            except Exception as exc:          # a failed frame is reported, the server goes on
                log.exception("frame failed")
                meta, jpeg = {"type": "error", "message": f"frame failed: {exc}"}, None
            if ws.closed:
                return
            try:
                await ws.send_json(meta)
                if jpeg is not None:
                    await ws.send_bytes(jpeg)
            except (ConnectionError, RuntimeError):
                return

    def app(self) -> web.Application:
        app = web.Application(client_max_size=self.max_message)
        for path in self.assets:
            app.router.add_get(path, self.asset)
        app.router.add_get("/ws", self.websocket)
        self.routes(app)
        app.on_shutdown.append(self._shutdown)
        return app

    async def _shutdown(self, app) -> None:
        self.executor.shutdown(wait=False)


class Viewer(FrameServer):
    """The PRT viewer's state: the session, the named environments (SH lighting, projected
    once)."""

    def __init__(self, session: RelightSession, envs: Sequence[tuple]):
        if not envs:
            raise ValueError("the viewer needs at least one environment")
        super().__init__({"/": (_asset("index.html"), "text/html"),
                          "/viewer.js": (_asset("viewer.js"), "text/javascript")})
        self.session = session
        self.env_names = [name for name, _ in envs]
        self.env_light = [np.asarray(light, np.float64) for _, light in envs]
        self.base_camera = session.camera

    def hello(self) -> dict:
        d = self.session.describe()
        what = f"{d['type']} order {d['order']} {d['form']}"
        if d["form"] == "cpca":
            what += f" (k = {d['clusters']}, n = {d['components']})"
        return {"type": "hello", "device": d["device"], "envs": self.env_names,
                "transfer": f"{what}, {d['vertices']:,} vertices", "width": d["width"],
                "height": d["height"]}

    def new_state(self) -> ViewState:
        return ViewState()

    def apply(self, state: ViewState, data) -> None:
        state.apply(data, len(self.env_names))

    def snapshot(self, state: ViewState) -> ViewState:
        return ViewState(**asdict(state))

    def render(self, state: ViewState) -> tuple:
        """(JPEG bytes, frame message) for ``state``; runs in the worker thread."""
        from PIL import Image
        t0 = time.perf_counter()
        camera = orbit(self.base_camera, state.yaw, state.pitch, state.zoom)
        camera_ms = 0.0
        if camera != self.session.camera:
            camera_ms = 1e3 * self.session.set_camera(camera)
        frame = self.session.frame(self.env_light[state.env], rotation_deg=state.rotation,
                                   exposure=state.exposure)
        buf = io.BytesIO()
        t1 = time.perf_counter()
        Image.fromarray(frame.rgba[..., :3]).save(buf, format="JPEG", quality=JPEG_QUALITY)
        encode_ms = 1e3 * (time.perf_counter() - t1)
        self.frames += 1
        meta = {"type": "frame", "id": state.id, "frame_ms": frame.timings["total_ms"],
                "camera_ms": camera_ms, "encode_ms": encode_ms,
                "server_ms": 1e3 * (time.perf_counter() - t0), "timings": frame.timings,
                "device": self.session.rt.name, "state": asdict(state)}
        return buf.getvalue(), meta


def serve(viewer: Viewer, host: str = "127.0.0.1", port: int = 8080,
          on_ready: Optional[callable] = None) -> None:
    """Serve until interrupted (Ctrl-C)."""
    async def main():
        runner = web.AppRunner(viewer.app())
        await runner.setup()
        site = web.TCPSite(runner, host, port)
        await site.start()
        if on_ready is not None:
            on_ready(site)
        try:
            await asyncio.Event().wait()
        finally:
            await runner.cleanup()
    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        pass
