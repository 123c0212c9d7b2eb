"""The animation viewer (``pyclrender view NAME.dti``) in a real headless Chromium, the same way
as tests/test_viewer_browser.py (Debian's chromium driven by Playwright; skipped with the reason
where either is absent, failing instead when CI is set): scrubbing shows the frame asked for,
play advances the frames by itself and pause stops it, dragging a light's marker moves the light
and changes the image, and the direction, cone, colour and add/remove controls each change
it."""
import math
import re
import subprocess
import sys
import time

import pytest

from pyclrender.device import all_devices, get_runtime, is_pocl
from test_viewer_browser import chromium, pixel_change, set_control, snapshot  # noqa: F401

FRAMES = list(range(0, 24, 4))
WIDTH, HEIGHT = 48, 27
SPOT = "spot:pos=-0.2,0.9,0.1:dir=0,-1,0:cone=40:color=8,8,7"


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """``pyclrender view`` on a tiny cornell-animated NAME.dti, in a subprocess."""
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("the viewer tests run on PoCL, which is not installed")
    from pyclrender.animation.precompute import Settings, precompute_animation
    from pyclrender.scene import load_scene
    dti = tmp_path_factory.mktemp("viewer-dti") / "c.dti"
    rt = get_runtime("pocl")
    try:
        precompute_animation(rt, load_scene("cornell-animated"), dti,
                             Settings(FRAMES, WIDTH, HEIGHT, 64, explore=0.2),
                             source="cornell-animated")
    finally:
        rt.close()
    proc = subprocess.Popen(
        [sys.executable, "-m", "pyclrender.cli.view", str(dti), "--light", SPOT, "--port", "0",
         "--device", "pocl"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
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
    yield {"url": url, "proc": proc}
    proc.terminate()
    proc.wait(10)


FIRST_FRAME = ("window.viewer && window.viewer.frames >= 1 && "
               "window.viewer.lastFrame && window.viewer.lastFrame.id >= 1")


def open_page(chromium, url):
    """A new page showing its first frame. Twice in full-suite runs (once in a clean-clone CI
    run, the second test's page, nothing else running) a page got no first frame in 60 s, and
    the same tests passed alone and in repeated runs of the viewer files; the cause is not
    found. So a page that shows nothing in 30 s is loaded again, once, with a warning that
    records what it held; a second miss fails."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    page = chromium.new_page(viewport={"width": 1000, "height": 800}, bypass_csp=True)
    page.goto(url)
    try:
        page.wait_for_function(FIRST_FRAME, timeout=30000)
    except PlaywrightTimeout:
        held = page.evaluate("window.viewer ? {frames: window.viewer.frames, lastFrame: "
                             "window.viewer.lastFrame, id: window.viewer.id, ready: "
                             "window.viewer.ws && window.viewer.ws.readyState, status: "
                             "(document.getElementById('status') || {}).textContent} : null")
        import warnings
        warnings.warn(f"the viewer page showed no first frame in 30 s; reloaded (it held "
                      f"{held})")
        page.reload()
        page.wait_for_function(FIRST_FRAME, timeout=60000)
    return page


def settled(page, timeout=30000):
    """Wait until the newest change the page sent is the one on screen."""
    page.wait_for_function("window.viewer.lastFrame && window.viewer.lastFrame.id >= "
                           "window.viewer.id", timeout=timeout)


def test_scrubbing_shows_the_frame_and_play_advances(chromium, served):
    page = open_page(chromium, served["url"])
    assert page.title() == "pyclrender animation viewer"
    assert page.evaluate("document.getElementById('view').width") == WIDTH
    assert page.evaluate("window.viewer.frameList") == FRAMES
    assert page.evaluate("window.viewer.lastFrame.frame") == 0
    snapshot(page, "f0")
    set_control(page, "timeline", 4)
    settled(page)
    assert page.evaluate("window.viewer.lastFrame.frame") == FRAMES[4]
    assert page.inner_text("#frame-out") == str(FRAMES[4])
    snapshot(page, "f4")
    assert pixel_change(page, "f0", "f4") > 1.0        # objects moved, the camera dollied
    set_control(page, "timeline", 0)
    settled(page)
    snapshot(page, "back")
    assert pixel_change(page, "f0", "back") < 0.5
    page.click("#play")
    assert page.inner_text("#play") == "pause"
    seen, deadline = set(), time.time() + 40
    while len(seen) < 3 and time.time() < deadline:
        seen.add(page.evaluate("window.viewer.lastFrame.frame"))
        time.sleep(0.05)
    assert len(seen) >= 3, seen                         # it plays by itself
    page.click("#play")
    assert page.inner_text("#play") == "play"
    settled(page)
    held = page.evaluate("window.viewer.lastFrame.frame")
    time.sleep(0.6)
    assert page.evaluate("window.viewer.lastFrame.frame") == held
    assert page.evaluate("window.viewer.state.frame") == held
    page.close()


def marker_on_screen(page, i=0):
    """Where light i's marker is drawn, in page coordinates."""
    box = page.locator("#overlay").bounding_box()
    m = page.evaluate(f"window.viewer.markers[{i}]")
    k = box["width"] / WIDTH
    return box["x"] + m["x"] * k, box["y"] + m["y"] * k


def test_dragging_a_light_and_editing_it_change_the_image(chromium, served):
    page = open_page(chromium, served["url"])
    snapshot(page, "a")
    before = page.evaluate("window.viewer.lights[0].pos")
    x, y = marker_on_screen(page)
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 150, y + 40, steps=5)
    page.mouse.up()
    settled(page)
    after = page.evaluate("window.viewer.lights[0].pos")
    assert after[0] > before[0] + 0.2          # dragged to the right: +x for this camera
    shown = page.evaluate("window.viewer.lastFrame.markers[0].pos")
    assert shown == pytest.approx(after, abs=1e-9)   # the server lit the frame with it
    nx, ny = marker_on_screen(page)
    assert abs(nx - (x + 150)) < 3 and abs(ny - (y + 40)) < 3   # the marker follows the pointer
    snapshot(page, "b")
    assert pixel_change(page, "a", "b") > 1.0
    set_control(page, "cone", 12)
    settled(page)
    assert page.evaluate("window.viewer.lastFrame.state.lights[0].cone") == 12
    snapshot(page, "c")
    assert pixel_change(page, "b", "c") > 1.0
    set_control(page, "dir-az", -90)            # turn the spot towards the red wall (-x)
    set_control(page, "dir-el", -30)            # and 60 degrees off the vertical
    settled(page)
    d = page.evaluate("window.viewer.lastFrame.state.lights[0].dir")
    c30 = math.cos(math.radians(30))
    assert d == pytest.approx([-c30, -0.5, 0.0], abs=1e-3)
    snapshot(page, "c2")
    assert pixel_change(page, "c", "c2") > 1.0
    snapshot(page, "c")
    set_control(page, "color", "#ff2000")
    settled(page)
    snapshot(page, "d")
    redder = page.evaluate("""([c, d]) => { let s = 0; for (let i = 0; i < window[c].length;
        i += 4) s += (window[d][i] - window[d][i + 2]) - (window[c][i] - window[c][i + 2]);
        return s; }""", ["c", "d"])
    assert redder > 0
    page.click("#add-area")
    settled(page)
    assert page.evaluate("window.viewer.lastFrame.state.lights.length") == 2
    snapshot(page, "e")
    assert pixel_change(page, "d", "e") > 1.0
    page.click("#remove")
    settled(page)
    assert page.evaluate("window.viewer.lastFrame.state.lights.length") == 1
    snapshot(page, "f")
    assert pixel_change(page, "d", "f") < 0.5
    assert served["proc"].poll() is None
    page.close()
