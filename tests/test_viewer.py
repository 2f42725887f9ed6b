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


def _canvas_pixels(page) -> np.ndarray:
    from io import BytesIO

    from PIL import Image

    png = page.locator("canvas").first.screenshot()
    return np.asarray(Image.open(BytesIO(png)).convert("RGB")).astype(int)


def _drawn_fraction(img: np.ndarray) -> float:
    background = np.median(img.reshape(-1, 3), axis=0)
    return float(np.mean(np.abs(img - background).sum(axis=2) > 40))


def test_cloud_is_drawn_and_the_radius_slider_recomputes(app, browser, tmp_path):
    page = browser.new_page(viewport={"width": 1000, "height": 700})
    page.goto(app.url())
    page.wait_for_selector("canvas", timeout=60000)
    _wait(lambda: len(app.server.get_clients()) >= 1, what="the browser to connect")
    time.sleep(4.0)  # scene messages and first frames
    img = _canvas_pixels(page)
    page.screenshot(path=str(tmp_path / "viewer.png"))
    assert _drawn_fraction(img) > 0.005, "nothing but background in the canvas"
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
    time.sleep(2.0)
    after = _canvas_pixels(page)
    assert np.mean(np.abs(after - img).sum(axis=2) > 30) > 0.0005, "the drawn ZMS layer did not change"
    page.close()


def test_several_tabs_and_a_reconnecting_tab(app, browser):
    pages = [browser.new_page() for _ in range(2)]
    for p in pages:
        p.goto(app.url())
        p.wait_for_selector("canvas", timeout=60000)
    _wait(lambda: len(app.server.get_clients()) >= 2, what="two clients")
    pages[0].reload()
    pages[0].wait_for_selector("canvas", timeout=60000)
    time.sleep(4.0)
    assert _drawn_fraction(_canvas_pixels(pages[0])) > 0.005, "a reloaded tab must get the scene again"
    for p in pages:
        p.close()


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
