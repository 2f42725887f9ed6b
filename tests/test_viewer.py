"""The viewer in a real headless Chromium (Debian's `chromium`, driven by Playwright).

Skipped where Playwright or Chromium is missing (CI installs both: `.ci/run`).
"""

import shutil
import socket
import time

import numpy as np
import pytest

from jaxzms import shapes, viewer

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
playwright = pytest.importorskip("playwright.sync_api")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium)")
ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(cond, timeout=60.0, what="condition"):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if cond():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def app():
    cloud = shapes.demo_scene(points_per_m2=4e5, seed=1)
    a = viewer.ViewerApp(viewer.Source(cloud, name="test"), radius=0.008, port=_free_port(),
                         export_dir=None)
    yield a
    a.stop()


@pytest.fixture(scope="module")
def browser():
    with playwright.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        yield b
        b.close()


def _shot(page) -> np.ndarray:
    """The middle of the view (away from the GUI panel and notifications), as RGB ints."""
    from io import BytesIO

    from PIL import Image

    img = np.asarray(Image.open(BytesIO(page.screenshot())).convert("RGB")).astype(int)
    h, w = img.shape[:2]
    return img[int(0.2 * h): int(0.95 * h), int(0.05 * w): int(0.7 * w)]


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.mean(np.abs(a - b).sum(axis=2) > 30))


def _settled(page, timeout=20.0) -> np.ndarray:
    """A screenshot once two in a row agree (the scene has arrived and been drawn)."""
    last, t0 = _shot(page), time.time()
    while time.time() - t0 < timeout:
        time.sleep(1.0)
        now = _shot(page)
        if _changed(now, last) < 5e-4:
            return now
        last = now
    return last


def _until_changed(page, ref, frac, timeout=40.0) -> float:
    """Poll screenshots until they differ from `ref` in more than `frac` of pixels."""
    t0, got = time.time(), 0.0
    while time.time() - t0 < timeout:
        got = _changed(_shot(page), ref)
        if got > frac:
            break
        time.sleep(0.5)
    return got


def _layers(app, visible: bool):
    for name in ("/cloud", "/zm", "/zms"):
        app._handles[name].visible = visible


def test_cloud_is_drawn_and_the_radius_slider_recomputes(app, browser, tmp_path):
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    page.goto(app.url())
    page.wait_for_selector("canvas", timeout=60000)
    _wait(lambda: len(app.server.get_clients()) >= 1, what="the browser to connect")
    shown = _settled(page)  # scene messages and first frames (software WebGL)
    page.screenshot(path=str(tmp_path / "viewer.png"))
    _layers(app, False)
    changed = _until_changed(page, shown, 0.003)
    _layers(app, True)
    assert changed > 0.003, "hiding the cloud layers changed nothing: the cloud is not drawn"
    shown = _settled(page)
    before_version, before_shift = app.version, app.shift.copy()
    slider = page.get_by_role("slider").first
    slider.focus()
    for _ in range(8):
        slider.press("ArrowRight")
    _wait(lambda: app.version > before_version, what="the slider to recompute the ZMS")
    _wait(lambda: abs(app.radius - 0.012) < 1e-9, what="rho to reach 12 mm")
    assert not np.allclose(app.shift, before_shift), "the ZMS layer did not change"
    ref = viewer.ViewerApp.compute(app, 0.012, 0.0)[1]
    np.testing.assert_allclose(app.shift, ref, atol=1e-7)
    assert _until_changed(page, shown, 0.0005) > 0.0005, "the drawn ZMS layer did not change"
    page.close()


def test_several_tabs_and_a_reconnecting_tab(app, browser):
    pages = [browser.new_page(viewport={"width": 1000, "height": 700}) for _ in range(2)]
    for p in pages:
        p.goto(app.url())
        p.wait_for_selector("canvas", timeout=60000)
    _wait(lambda: len(app.server.get_clients()) >= 2, what="two clients")
    pages[1].close()  # two tabs were served; one is enough for the reload check (software GL is slow)
    pages[0].reload()
    pages[0].wait_for_selector("canvas", timeout=60000)
    _wait(lambda: len(app.server.get_clients()) >= 1, what="the reloaded tab to reconnect")
    shown = _settled(pages[0], timeout=15.0)
    _layers(app, False)
    changed = _until_changed(pages[0], shown, 0.003)
    _layers(app, True)
    assert changed > 0.003, "a reloaded tab must get the scene again"
    pages[0].close()


def test_busy_port_moves_to_the_next_free_one():
    cloud = shapes.sphere(2000, 0.05)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        a = viewer.ViewerApp(viewer.Source(cloud), port=busy, export_dir=None)
        try:
            assert a.port != busy and str(a.port) in a.url()
        finally:
            a.stop()


def test_picking_export_and_bad_input(app, tmp_path):
    from types import SimpleNamespace

    # A click's ray straight down onto a cloud point picks that point.
    target = int(np.argmax(app.cloud[:, 2]))  # the highest point: nothing in front of it
    ray = SimpleNamespace(ray_origin=tuple(app.cloud[target] + [0, 0, 0.5]), ray_direction=(0.0, 0.0, -1.0))
    app._on_click(ray)
    assert int(app.gui_index.value) == target
    app.export_dir = tmp_path
    app.gui_index.value = 5
    app._draw_pick()
    assert "point 5:" in app.gui_pick_info.content
    files = app.export()
    from jaxzms import io

    np.testing.assert_allclose(io.read_cloud(files["cloud"]), app.cloud, atol=0)
    np.testing.assert_allclose(io.read_zms_array(files["zms_array"]), app.shift, atol=1e-9)
    with pytest.raises(ValueError, match="no finite points"):
        viewer.ViewerApp(viewer.Source(np.full((4, 3), np.nan)), port=_free_port())
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no cloud.pcd"):
        viewer.load_source(tmp_path / "empty")
