"""The animation viewer's server on a tiny NAME.dti, in process (aiohttp's test server): the
stateless ``POST /render`` equals DTISession.frame for the same lights and frame (bit for bit),
the WebSocket sets the frame and the lights and streams the image, a moved light changes it, bad
messages are answered and change nothing, other origins are refused, and ``pyclrender view``
dispatches on the path with clear errors."""
import asyncio
import io
import json

import numpy as np
import pytest
from aiohttp import WSMsgType
from aiohttp.test_utils import TestClient, TestServer
from PIL import Image

from pyclrender.animation.lights import light_to_table, parse_light
from pyclrender.animation.precompute import Settings, precompute_animation
from pyclrender.animation.session import DTISession
from pyclrender.device import all_devices, get_runtime, is_pocl
from pyclrender.scene import load_scene
from pyclrender.viewer import AnimationViewer

FRAMES = [0, 6, 12]
SPOT = "spot:pos=0.1,0.9,0.2:dir=0,-1,-0.2:cone=45:color=5,5,4"
POINT = "point:pos=0.4,0.2,0.6:color=1,1,1.5"


@pytest.fixture(scope="module")
def dti(tmp_path_factory):
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("the viewer tests run on PoCL, which is not installed")
    path = tmp_path_factory.mktemp("dti") / "c.dti"
    rt = get_runtime("pocl")
    try:
        precompute_animation(rt, load_scene("cornell-animated"), path,
                             Settings(FRAMES, 24, 14, 64, explore=0.25),
                             source="cornell-animated")
    finally:
        rt.close()
    return path


@pytest.fixture(scope="module")
def sessions(dti):
    """(the viewer's session, a second session on the same file for the reference)."""
    rt = get_runtime("pocl")
    yield DTISession(rt, dti), DTISession(rt, dti)
    rt.close()


def run_client(viewer, body):
    async def main():
        async with TestClient(TestServer(viewer.app())) as client:
            return await body(client)
    return asyncio.run(main())


async def post(client, data, **headers):
    r = await client.post("/render", data=json.dumps(data), headers=headers)
    return r.status, await r.read()


def tables(*specs):
    return [light_to_table(parse_light(s)) for s in specs]


def moved(specs, dx):
    out = tables(*specs)
    out[0]["pos"][0] += dx
    return out


def test_render_equals_the_session_and_a_moved_light_changes_it(sessions):
    session, ref = sessions
    viewer = AnimationViewer(session, [parse_light(SPOT)])

    async def body(client):
        got = {}
        for t in (6, 12):
            for layer in ("beauty", "indirect"):
                status, data = await post(client, {"frame": t, "lights": tables(SPOT, POINT),
                                                   "layer": layer})
                assert status == 200
                got[t, layer] = np.load(io.BytesIO(data))
        status, data = await post(client, {"frame": 6, "lights": moved([SPOT, POINT], -0.5)})
        got["moved"] = np.load(io.BytesIO(data))
        status, png = await post(client, {"frame": 6, "lights": tables(SPOT), "format": "png"})
        assert status == 200 and png[:8] == b"\x89PNG\r\n\x1a\n"
        got["png"] = np.asarray(Image.open(io.BytesIO(png)))
        return got

    got = run_client(viewer, body)
    lights = [parse_light(SPOT), parse_light(POINT)]
    for t in (6, 12):
        want = ref.frame(t, lights)
        for layer in ("beauty", "indirect"):
            assert got[t, layer].shape == (14, 24, 3) and got[t, layer].dtype == np.float32
            np.testing.assert_array_equal(got[t, layer], want[layer])
    a, b = got[6, "beauty"], got["moved"]
    assert np.abs(a - b).mean() > 0.05 * np.abs(a).mean()
    assert got["png"].shape == (14, 24, 3) and got["png"].std() > 5


def jpeg(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), np.float64)


async def next_frame(ws, want_id):
    """The frame message with id >= want_id and its image (errors fail the test)."""
    while True:
        msg = await ws.receive(timeout=60)
        assert msg.type == WSMsgType.TEXT, msg
        meta = json.loads(msg.data)
        assert meta["type"] == "frame", meta
        img = await ws.receive(timeout=60)
        assert img.type == WSMsgType.BINARY
        if meta["id"] >= want_id:
            return meta, jpeg(img.data)


async def next_error(ws):
    while True:
        msg = await ws.receive(timeout=60)
        if msg.type == WSMsgType.TEXT and json.loads(msg.data)["type"] == "error":
            return json.loads(msg.data)["message"]


def test_websocket_sets_frame_and_lights_and_streams_images(sessions):
    session, ref = sessions
    viewer = AnimationViewer(session, [parse_light(SPOT)])

    async def body(client):
        ws = await client.ws_connect("/ws")
        hello = await ws.receive_json(timeout=60)
        first, img0 = await next_frame(ws, 0)
        await ws.send_json({"type": "set", "id": 1, "frame": 12})
        m12, img12 = await next_frame(ws, 1)
        await ws.send_json({"type": "set", "id": 2, "lights": moved([SPOT], 0.6)})
        mv, img_moved = await next_frame(ws, 2)
        await ws.send_json({"type": "set", "id": 3, "lights": tables(SPOT), "exposure": 1.0,
                            "layer": "indirect"})
        m3, _ = await next_frame(ws, 3)
        await ws.close()
        return hello, first, img0, m12, img12, mv, img_moved, m3

    hello, first, img0, m12, img12, mv, img_moved, m3 = run_client(viewer, body)
    assert hello["type"] == "hello" and hello["frames"] == FRAMES and hello["fps"] == 24
    assert (hello["width"], hello["height"]) == (24, 14)
    assert hello["lights"] == tables(SPOT) and hello["scene"] == "cornell-animated"
    assert first["frame"] == 0 and img0.shape == (14, 24, 3)
    assert m12["frame"] == 12 and np.abs(img12 - img0).mean() > 1.0     # the camera dollied
    assert mv["markers"][0]["pos"] == pytest.approx([0.7, 0.9, 0.2])
    assert np.abs(img_moved - img12).mean() > 1.0
    assert m3["state"]["layer"] == "indirect" and m3["state"]["exposure"] == 1.0
    cam = mv["camera"]
    assert np.dot(cam["forward"], cam["right"]) == pytest.approx(0, abs=1e-9)
    assert viewer.connections == 0


def test_bad_messages_are_answered_and_change_nothing(sessions):
    session, _ = sessions
    viewer = AnimationViewer(session, [parse_light(SPOT)])
    bad = [("not json", "not JSON"),
           ({"type": "set", "frame": 5}, "frame must be a precomputed frame (0, 6, 12)"),
           ({"type": "set", "frame": 6, "lights": [{"type": "spot", "pos": [0, 0],
                                                     "color": 1}]}, "lights[0]: pos: expected 3"),
           ({"type": "set", "lights": [{"type": "laser", "pos": [0, 0, 0]}]},
            "unknown light kind 'laser'"),
           ({"type": "set", "lights": [{"type": "point", "pos": [0, 0, 0], "color": 1,
                                         "cone": 3}]}, "unknown key 'cone'"),
           ({"type": "set", "lights": "spot"}, "lights must be a list"),
           ({"type": "set", "lights": tables(POINT) * 65}, "at most 64 lights"),
           ({"type": "set", "exposure": 99}, "exposure must be a number"),
           ({"type": "set", "layer": "normal"}, "layer must be one of"),
           ({"type": "set", "zoom": 2}, "unknown field 'zoom'"),
           ([1, 2], "expected a JSON object")]

    async def body(client):
        ws = await client.ws_connect("/ws")
        await ws.receive_json(timeout=60)
        await next_frame(ws, 0)
        messages = []
        for msg, _ in bad:
            await ws.send_str(msg if isinstance(msg, str) else json.dumps(msg))
            messages.append(await next_error(ws))
        await ws.send_json({"type": "set", "id": 9, "frame": 6})
        meta, _ = await next_frame(ws, 9)
        await ws.close()
        http = []
        for data in ({"frame": 6}, {"frame": 7, "lights": []}, {"frame": 6, "lights": [],
                                                                  "format": "exr"}, [6]):
            status, text = await post(client, data)
            http.append((status, json.loads(text)["message"]))
        other = await post(client, {"frame": 6, "lights": []}, Origin="http://evil.example")
        r = await client.get("/ws", headers={"Upgrade": "websocket", "Connection": "Upgrade",
                                             "Sec-WebSocket-Version": "13",
                                             "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
                                             "Origin": "http://evil.example"})
        paths = [(await client.get(p)).status for p in ("/viewer.js", "/index.html",
                                                          "/meta.json", "/../setup.cfg")]
        page = await (await client.get("/")).text()
        return messages, meta, http, other[0], r.status, paths, page

    messages, meta, http, other, ws_status, paths, page = run_client(viewer, body)
    for (msg, want), got in zip(bad, messages):
        assert want in got, (msg, got)
    # the rejected messages changed nothing: the frame's lights and exposure are the first ones
    assert meta["frame"] == 6 and meta["state"]["lights"] == tables(SPOT)
    assert meta["state"]["exposure"] == 0.0 and meta["state"]["layer"] == "beauty"
    assert http[0] == (400, "lights is required")
    assert http[1][0] == 400 and "precomputed frame" in http[1][1]
    assert http[2][0] == 400 and "format must be npy or png" in http[2][1]
    assert http[3][0] == 400 and "expected a JSON object" in http[3][1]
    assert other == 403 and ws_status == 403
    assert all(s in (403, 404) for s in paths), paths
    assert "pyclrender animation viewer" in page and "animation.js" in page


def test_view_dispatches_on_the_path_with_clear_errors(dti, tmp_path, capsys):
    from pyclrender.cli import main

    cases = [([str(tmp_path / "x.txt")], "expected a NAME.prt, NAME.cpca or NAME.dti"),
             ([str(tmp_path / "missing.dti")], "not a NAME.dti folder"),
             ([str(dti), "--env", "constant:1,1,1"], "--env is for PRT transfer"),
             ([str(dti), "--width", "100"], "--width is for PRT transfer"),
             ([str(dti), "--light", "spot:pos=0,0:color=1"], "pos: expected 3"),
             ([str(dti), "--lights", str(tmp_path / "none.toml")], "lights file not found"),
             ([str(tmp_path / "x.prt"), "--light", POINT], "--light and --lights are for a "
                                                          "NAME.dti")]
    for args, want in cases:
        assert main(["view", *args, "--port", "0", "--device", "pocl"]) == 2, args
        assert want in capsys.readouterr().err, args


def test_light_tables_round_trip(tmp_path):
    """What the viewer sends the page (light_to_table) parses back to the same light."""
    from pyclrender.animation.lights import light_from_table, load_lights
    f = tmp_path / "l.toml"
    f.write_text('[[light]]\ntype = "area"\npos = [0, 0.9, 0]\ndir = [0, -1, 0.2]\n'
                 'size = [0.4, 0.2]\ncolor = [3, 2, 1]\nsamples = 3\n'
                 'keyframes = [{frame = 0}, {frame = 12, pos = [0.5, 0.9, 0], color = [1, 1, 1]}]\n')
    lights = [parse_light(SPOT), parse_light(POINT), *load_lights(f)]
    for light in lights:
        table = json.loads(json.dumps(light_to_table(light)))     # as it travels
        back = light_from_table(table, "x")
        assert back.kind == light.kind and len(back.keys) == len(light.keys)
        for name in ("position", "direction", "color", "size", "cone", "falloff", "samples"):
            assert getattr(back, name) == pytest.approx(getattr(light, name)), name
        for t in (0, 6, 20):        # the keyframes too
            assert back.at(t).position == pytest.approx(light.at(t).position)
            assert back.at(t).color == pytest.approx(light.at(t).color)
    assert lights[2].at(6).position != lights[2].at(0).position
