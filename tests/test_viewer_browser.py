"""The viewer in a real headless Chromium (Debian's package, driven by Playwright): the page loads,
the rotation control changes the image (pixels compared), the frame time appears, a dropped
connection is survived, bad messages are answered and do not stop the server, two tabs work at
once, and nothing outside the page and its script is served. Also measures how long a control
change takes to reach the page as a new image.

Without Chromium (or Playwright) the browser tests skip with the reason, except when the
environment variable CI is set: there they fail, so CI cannot pass without running them.
"""
import http.client
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from urllib.parse import urlsplit

import numpy as np
import pytest
import trimesh

from pyclrender.device import all_devices, get_runtime, is_pocl
from pyclrender.imageio import write_exr
from pyclrender.prt.mesh import prt_mesh
from pyclrender.prt.spec import TransferSpec
from pyclrender.prt.storage import precompute_to_folder

WIDTH, HEIGHT = 640, 360


def _missing(reason: str):
    if os.environ.get("CI"):
        pytest.fail(f"{reason} (CI is set: the browser tests must run there)", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="module")
def chromium():
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        _missing("no chromium on PATH: apt-get install -y chromium")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing('playwright is not installed: pip install ".[test]"')
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=path, headless=True,
                                    args=["--no-sandbox", "--disable-gpu"])
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """``pyclrender view`` on a small glossy transfer, with two environments, in a subprocess."""
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("the viewer tests run on PoCL, which is not installed")
    base = tmp_path_factory.mktemp("viewer")
    m = trimesh.creation.icosphere(3)
    v = m.vertices * (1.0 + 0.4 * np.maximum(m.vertices[:, 1:2], 0.0) ** 4)
    rt = get_runtime("pocl")
    try:
        prt = precompute_to_folder(rt, prt_mesh(v, m.faces), TransferSpec(
            kind="glossy", order=4, samples=128, material="phong:20", albedo=0.3, specular=0.7),
            base / "ball.prt")
    finally:
        rt.close()
    # an environment with a bright warm sun on one side: turning it changes the image a lot
    h, w = 32, 64
    phi = (np.arange(w) + 0.5) / w * 2 * np.pi
    env = np.zeros((h, w, 3), np.float32) + (0.05, 0.07, 0.12)
    env[4:14, :, :] += np.maximum(np.cos(phi), 0.0)[None, :, None] ** 8 * (4.0, 3.0, 1.5)
    write_exr(base / "sun.exr", {"beauty": env})
    proc = subprocess.Popen(
        [sys.executable, "-m", "pyclrender.cli.view", str(prt), "--env", str(base / "sun.exr"),
         "--env", "constant:0.5,0.6,0.9", "--port", "0", "--device", "pocl",
         "--width", str(WIDTH), "--height", str(HEIGHT)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    url, lines = None, []
    deadline = time.time() + 120
    while time.time() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        found = re.search(r"open (http://\S+/)", line)
        if found:
            url = found.group(1)
            break
    if url is None:
        proc.kill()
        pytest.fail("pyclrender view did not start:\n" + "".join(lines))
    yield {"url": url, "proc": proc, "prt": prt}
    proc.terminate()
    proc.wait(10)


def open_page(chromium, url):
    # the page forbids eval (CSP); Playwright's wait_for_function needs it in the test only
    page = chromium.new_page(viewport={"width": 900, "height": 600}, bypass_csp=True)
    page.goto(url)
    page.wait_for_function("window.viewer && window.viewer.frames >= 1", timeout=60000)
    return page


def snapshot(page, name):
    page.evaluate("""(name) => { const c = document.getElementById('view');
        window[name] = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; }""", name)


def pixel_change(page, a, b) -> float:
    """Mean absolute difference (0..255) between two snapshots taken in the page."""
    return page.evaluate("""([a, b]) => { const x = window[a], y = window[b]; let s = 0;
        for (let i = 0; i < x.length; i += 4) s += Math.abs(x[i] - y[i]) + Math.abs(x[i + 1] -
        y[i + 1]) + Math.abs(x[i + 2] - y[i + 2]); return s / (3 * x.length / 4); }""", [a, b])


def set_control(page, element_id, value) -> int:
    """Move a slider as a user does (value + input event); returns the change's id."""
    return page.evaluate("""([id, v]) => { const e = document.getElementById(id); e.value = v;
        e.dispatchEvent(new Event('input')); return window.viewer.id; }""", [element_id, value])


def wait_for_id(page, change_id, timeout=30000):
    from playwright.sync_api import TimeoutError as PlaywrightTimeout  # present: the page is
    try:
        page.wait_for_function("(id) => window.viewer.lastFrame && "
                               "window.viewer.lastFrame.id >= id", arg=change_id, timeout=timeout)
    except PlaywrightTimeout:
        state = page.evaluate("""() => ({status: document.getElementById('status').textContent,
            socket: window.viewer.ws ? window.viewer.ws.readyState : null, id: window.viewer.id,
            frames: window.viewer.frames,
            last: window.viewer.lastFrame ? window.viewer.lastFrame.id : null})""")
        pytest.fail(f"no frame for change {change_id} in {timeout / 1000:g} s; page: {state}")


def test_page_loads_and_rotation_changes_the_image(chromium, served):
    page = open_page(chromium, served["url"])
    assert page.title() == "pyclrender viewer"
    assert page.evaluate("document.getElementById('view').width") == WIDTH
    snapshot(page, "before")
    wait_for_id(page, set_control(page, "rotation", 150))
    snapshot(page, "after")
    assert pixel_change(page, "before", "after") > 2.0
    wait_for_id(page, set_control(page, "rotation", 0))
    snapshot(page, "back")
    assert pixel_change(page, "before", "back") < 0.5     # the same state draws the same image
    ms = float(page.inner_text("#frame-ms"))
    assert 0 < ms < 10000
    assert page.inner_text("#device").strip() not in ("", "–")
    assert "glossy order 4" in page.inner_text("#transfer")
    page.close()


def test_control_change_to_new_image_latency(chromium, served):
    page = open_page(chromium, served["url"])
    latencies = []
    for i in range(12):
        t0 = page.evaluate("performance.now()")
        change = set_control(page, "rotation", 10 + 25 * i)
        wait_for_id(page, change)
        latencies.append(page.evaluate("window.viewer.lastFrame.shownAt") - t0)
    med = statistics.median(latencies)
    print(f"control change to new image at {WIDTH}x{HEIGHT}: median {med:.0f} ms, "
          f"max {max(latencies):.0f} ms (goal <= 200 ms on PoCL)")
    assert med < 2000                 # a loose bound: timings on a shared machine vary
    page.close()


def test_orbit_exposure_and_environment_controls(chromium, served):
    page = open_page(chromium, served["url"])
    snapshot(page, "a")
    box = page.locator("#view").bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 120, y + 30, steps=4)
    page.mouse.up()
    page.wait_for_function("window.viewer.lastFrame.camera_ms > 0 && "
                           "window.viewer.lastFrame.id >= window.viewer.id", timeout=30000)
    snapshot(page, "b")
    assert pixel_change(page, "a", "b") > 1.0
    wait_for_id(page, set_control(page, "exposure", 2))
    snapshot(page, "c")
    brighter = page.evaluate("""([b, c]) => { let s = 0; for (let i = 0; i < window[b].length;
        i += 4) s += window[c][i] - window[b][i]; return s; }""", ["b", "c"])
    assert brighter > 0
    page.select_option("#env", "1")
    page.wait_for_function("window.viewer.lastFrame.state.env === 1", timeout=30000)
    page.close()


def test_dropped_connection_and_bad_messages_are_survived(chromium, served):
    page = open_page(chromium, served["url"])
    # drop the socket, then wait for the page's own reconnect: a new socket, open. The status
    # alone would race: it reads 'connected' until the dropped socket's close handshake ends, and
    # a change made meanwhile goes nowhere until the new socket opens. The timeout allows for a
    # close handshake that the browser gives up on rather than completes.
    page.evaluate("window.droppedWs = window.viewer.ws; window.droppedWs.close()")
    page.wait_for_function("window.viewer.ws !== window.droppedWs && "
                           "window.viewer.ws.readyState === WebSocket.OPEN && "
                           "document.getElementById('status').textContent === 'connected'",
                           timeout=90000)
    snapshot(page, "a")
    wait_for_id(page, set_control(page, "rotation", 200))
    snapshot(page, "b")
    assert pixel_change(page, "a", "b") > 2.0
    for bad in ['not json', '{"type": "set", "env": 99}', '{"type": "set", "zoom": "near"}',
                '{"type": "set", "rotation": 1e400}', '{"type": "jump"}', '[1, 2]',
                '{"type": "set", "exposure": 1, "colour": 3}']:
        page.evaluate("(m) => window.viewer.ws.send(m)", bad)
        page.wait_for_function("document.getElementById('status').textContent"
                               ".startsWith('server:')", timeout=10000)
        page.evaluate("document.getElementById('status').textContent = ''")
    page.evaluate("window.viewer.ws.send(new Uint8Array([1, 2, 3]))")
    page.wait_for_function("document.getElementById('status').textContent.startsWith('server:')",
                           timeout=10000)
    # a rejected message changes nothing; the connection and the server still work
    wait_for_id(page, set_control(page, "rotation", 40))
    assert page.evaluate("window.viewer.lastFrame.state.exposure") == 0
    assert page.evaluate("window.viewer.ws.readyState") == 1
    assert served["proc"].poll() is None
    page.close()


@pytest.mark.slow
def test_two_tabs_at_once(chromium, served):
    a, b = open_page(chromium, served["url"]), open_page(chromium, served["url"])
    ia = set_control(a, "rotation", 90)
    ib = set_control(b, "rotation", 270)
    wait_for_id(a, ia)
    wait_for_id(b, ib)
    assert a.evaluate("window.viewer.lastFrame.state.rotation") == 90
    assert b.evaluate("window.viewer.lastFrame.state.rotation") == 270
    snapshot(a, "x")
    snapshot(b, "x")
    ax = a.evaluate("Array.from(window.x.slice(0, 400000))")
    bx = b.evaluate("Array.from(window.x.slice(0, 400000))")
    assert np.abs(np.array(ax) - np.array(bx)).mean() > 1.0   # each tab sees its own view
    a.close()
    b.close()


def raw_get(url, path):
    """GET with the path sent exactly as written (no client-side normalisation)."""
    u = urlsplit(url)
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
    conn.putrequest("GET", path, skip_accept_encoding=True)
    conn.endheaders()
    r = conn.getresponse()
    body = r.read()
    conn.close()
    return r.status, body


def test_nothing_outside_the_served_set_is_readable(served):
    url = served["url"]
    status, body = raw_get(url, "/")
    assert status == 200 and b"pyclrender viewer" in body
    assert raw_get(url, "/viewer.js")[0] == 200
    prt = served["prt"]
    for path in ["/../../../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "/static/viewer.js",
                 "/index.html/../../setup.cfg", "/meta.json", f"/{prt.name}/meta.json",
                 str(prt / "meta.json"), "//etc/passwd", "/viewer.js/..%2f..%2fserver.py",
                 "/pyclrender/viewer/server.py", "/ws/../../etc/passwd"]:
        status, body = raw_get(url, path)
        assert status in (400, 403, 404), (path, status)
        assert b"root:" not in body and b"pyclrender-prt" not in body
    # a WebSocket from another site's page is refused
    u = urlsplit(url)
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
    conn.request("GET", "/ws", headers={"Upgrade": "websocket", "Connection": "Upgrade",
                                        "Sec-WebSocket-Version": "13",
                                        "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==",
                                        "Origin": "http://evil.example"})
    assert conn.getresponse().status == 403
    conn.close()
    assert served["proc"].poll() is None
