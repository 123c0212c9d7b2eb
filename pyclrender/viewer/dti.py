"""The animation viewer: a NAME.dti's frames relit under lights edited in the page.

It follows the PRT viewer's server (:class:`~pyclrender.viewer.server.FrameServer`: two assets
served from memory, a WebSocket whose Origin must be this site, one worker thread that owns the
:class:`~pyclrender.animation.session.DTISession`, a tab's changes merged while its frame is
made, a malformed message answered with an error and nothing else changed). Each tab has its own
frame, lights, exposure and layer.

Messages from the page (JSON text over ``/ws``), every field optional::

    {"type": "set", "id": 7, "frame": 12, "exposure": 0.5, "layer": "beauty",
     "lights": [{"type": "spot", "pos": [0, 0.9, 0], "dir": [0, -1, 0], "cone": 40,
                 "falloff": 10, "color": [6, 5, 4]}, ...]}

``lights`` replaces the whole list; each light is a table of ``--lights FILE.toml`` (the same
keys and checks, keyframes included). The server answers each change with a ``frame`` message
(the frame, the id of the last change applied, timings, that frame's camera and each light's
position and direction at that frame, for the page's markers) and the JPEG right after it.

``POST /render`` takes the same fields (``frame`` and ``lights`` required) plus ``"format": "npy"``
(the float32 (H, W, 3) layer itself, linear) or ``"png"`` (tone-mapped like the page), and answers
with that one image: stateless, for scripts and tests. Bad input is a 400 naming the field.
"""
from __future__ import annotations

import asyncio
import io
import json
import math
import time
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np
from aiohttp import web

from ..animation.lights import Light, LightError, light_from_table, light_to_table
from ..animation.session import DTISession
from ..imageio.png import tonemap_srgb
from .server import JPEG_QUALITY, BadMessage, FrameServer, _asset

MAX_LIGHTS = 64
LAYERS = ("beauty", "indirect", "direct")
EXPOSURE = (-20.0, 20.0)


@dataclass
class AnimationState:
    """A tab's view: the frame, the lights (tables as sent, and parsed), exposure, layer."""

    frame: int
    lights: list = field(default_factory=list)      # Light objects
    exposure: float = 0.0
    layer: str = "beauty"
    id: int = 0

    def apply(self, msg, frames: list, require: tuple = (), allow: tuple = ()) -> None:
        """Apply a ``{"type": "set", ...}`` message; every field is checked before any is set.
        ``require``: fields that must be there; ``allow``: others to pass over (the caller's)."""
        if not isinstance(msg, dict) or msg.get("type") != "set":
            raise BadMessage('expected a JSON object {"type": "set", ...}')
        missing = [k for k in require if k not in msg]
        if missing:
            raise BadMessage(f"{missing[0]} is required")
        changes = {}
        for key, value in msg.items():
            if key == "type":
                continue
            if key == "id":
                if not isinstance(value, int) or isinstance(value, bool):
                    raise BadMessage(f"id must be an integer, got {value!r}")
                changes["id"] = value
            elif key == "frame":
                if not isinstance(value, int) or isinstance(value, bool) or value not in frames:
                    raise BadMessage(f"frame must be a precomputed frame ({_frames(frames)}), "
                                     f"got {value!r}")
                changes["frame"] = value
            elif key == "exposure":
                lo, hi = EXPOSURE
                if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                        not math.isfinite(value) or not lo <= value <= hi:
                    raise BadMessage(f"exposure must be a number in [{lo:g}, {hi:g}], "
                                     f"got {value!r}")
                changes["exposure"] = float(value)
            elif key == "layer":
                if value not in LAYERS:
                    raise BadMessage(f"layer must be one of {', '.join(LAYERS)}, got {value!r}")
                changes["layer"] = value
            elif key == "lights":
                changes["lights"] = parse_lights(value)
            elif key in allow:
                continue
            else:
                raise BadMessage(f"unknown field {key!r}; expected frame, lights, exposure, "
                                 f"layer, id")
        for key, value in changes.items():
            setattr(self, key, value)


def _frames(frames: list) -> str:
    return f"{frames[0]}..{frames[-1]}" if frames == list(range(frames[0], frames[-1] + 1)) \
        else ", ".join(map(str, frames))


def parse_lights(value) -> list:
    """Lights from a JSON list of tables; BadMessage names the light, key and value."""
    if not isinstance(value, list):
        raise BadMessage(f"lights must be a list of light tables, got {value!r}"[:200])
    if len(value) > MAX_LIGHTS:
        raise BadMessage(f"lights: at most {MAX_LIGHTS} lights, got {len(value)}")
    out = []
    for i, table in enumerate(value):
        if not isinstance(table, dict):
            raise BadMessage(f"lights[{i}]: a table such as {{\"type\": \"point\", \"pos\": "
                             f"[0, 1, 0], \"color\": [1, 1, 1]}}, got {table!r}"[:200])
        try:
            out.append(light_from_table(table, f"lights[{i}]"))
        except LightError as exc:
            raise BadMessage(str(exc)) from None
    return out


def default_light(lo, hi) -> Light:
    """A point light in the upper middle of the scene's bounds, bright enough to see by."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    pos = (lo + hi) / 2 + (0.0, 0.3 * (hi[1] - lo[1]), 0.0)
    c = float(np.sum((hi - lo) ** 2)) / 4
    return Light("point", tuple(map(float, pos)), (c, c, c))


class AnimationViewer(FrameServer):
    """The server's state for one NAME.dti: the session and the starting lights."""

    max_message = 65536       # a list of up to MAX_LIGHTS light tables

    def __init__(self, session: DTISession, lights: Optional[list] = None):
        super().__init__({"/": (_asset("animation.html"), "text/html"),
                          "/animation.js": (_asset("animation.js"), "text/javascript")})
        self.session = session
        self.lo, self.hi = (tuple(float(x) for x in b) for b in session.scene.bounds())
        self.lights = list(lights) if lights else [default_light(self.lo, self.hi)]
        anim = session.scene.animation
        self.fps = float(anim.fps) if anim is not None else 24.0
        self._cameras = {}

    def hello(self) -> dict:
        s, p = self.session, self.session.params
        form = "dense rows" if s.dense else f"{s.n_clusters} clusters x {s.n_basis - 1} " \
                                            f"components"
        return {"type": "hello", "device": s.rt.name, "scene": s.scene.name,
                "frames": s.frames, "fps": self.fps, "width": s.width, "height": s.height,
                "lights": [light_to_table(x) for x in self.lights],
                "bounds": [list(self.lo), list(self.hi)],
                "transfer": f"{p['scene']}: {len(s.frames)} frames, {s.n_gathers:,} gathers, "
                            f"{form}"}

    def new_state(self) -> AnimationState:
        return AnimationState(self.session.frames[0], list(self.lights))

    def apply(self, state: AnimationState, data) -> None:
        state.apply(data, self.session.frames)

    def snapshot(self, state: AnimationState) -> AnimationState:
        return replace(state, lights=list(state.lights))

    def camera(self, t: int) -> dict:
        """Frame ``t``'s pinhole for the page's light markers: eye, unit right/up/forward and
        the half-extents of the image plane at distance 1 (x right, y up)."""
        if t not in self._cameras:
            cam = self.session.scene.at_frame(t).camera
            r, u, f = cam.basis()
            ty = math.tan(math.radians(cam.fov) / 2)
            self._cameras[t] = {"eye": list(map(float, cam.eye)), "right": r.tolist(),
                                "up": u.tolist(), "forward": f.tolist(),
                                "tan_x": ty * cam.aspect, "tan_y": ty}
        return self._cameras[t]

    def layers(self, state: AnimationState) -> dict:
        """The relit frame's float layers; runs in the worker thread."""
        return self.session.frame(state.frame, state.lights)

    def render(self, state: AnimationState) -> tuple:
        """(JPEG bytes, frame message) for ``state``; runs in the worker thread."""
        from PIL import Image
        t0 = time.perf_counter()
        out = self.layers(state)
        timings = dict(self.session.last_ms)
        t1 = time.perf_counter()
        buf = io.BytesIO()
        Image.fromarray(tonemap_srgb(out[state.layer], state.exposure)).save(
            buf, format="JPEG", quality=JPEG_QUALITY)
        encode_ms = 1e3 * (time.perf_counter() - t1)
        self.frames += 1
        at = [x.at(state.frame) for x in state.lights]
        meta = {"type": "frame", "id": state.id, "frame": state.frame,
                "frame_ms": timings.get("frame_ms", 0.0),
                "upload_ms": timings.get("upload_ms", 0.0), "encode_ms": encode_ms,
                "server_ms": 1e3 * (time.perf_counter() - t0), "device": self.session.rt.name,
                "camera": self.camera(state.frame),
                "markers": [{"pos": list(x.position), "dir": list(x.direction),
                             "kind": x.kind} for x in at],
                "state": {"frame": state.frame, "exposure": state.exposure,
                          "layer": state.layer, "lights": [light_to_table(x)
                                                           for x in state.lights]}}
        return buf.getvalue(), meta

    # -- the stateless HTTP render -----------------------------------------------------------
    def routes(self, app: web.Application) -> None:
        app.router.add_post("/render", self.render_http)

    async def render_http(self, request: web.Request) -> web.Response:
        self.check_origin(request)
        try:
            try:
                data = json.loads(await request.text())
            except ValueError as exc:
                raise BadMessage(f"not JSON ({exc})") from None
            if not isinstance(data, dict) or "type" in data:
                raise BadMessage('expected a JSON object {"frame": T, "lights": [...], ...}')
            data = {"type": "set", **data}
            fmt = data.get("format", "npy")
            if fmt not in ("npy", "png"):
                raise BadMessage(f"format must be npy or png, got {fmt!r}")
            state = AnimationState(self.session.frames[0])
            state.apply(data, self.session.frames, require=("frame", "lights"),
                        allow=("format",))
        except BadMessage as exc:
            return web.json_response({"type": "error", "message": str(exc)}, status=400)
        loop = asyncio.get_running_loop()
        out = await loop.run_in_executor(self.executor, self.layers, state)
        image = out[state.layer]
        buf = io.BytesIO()
        if fmt == "npy":
            np.save(buf, np.ascontiguousarray(image, np.float32))
            ctype = "application/octet-stream"
        else:
            from PIL import Image
            Image.fromarray(tonemap_srgb(image, state.exposure)).save(buf, format="PNG")
            ctype = "image/png"
        return web.Response(body=buf.getvalue(), content_type=ctype,
                            headers={"Cache-Control": "no-store"})
