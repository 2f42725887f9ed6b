"""The viewer: its sources, and its ZMS against the NumPy oracles on fresh clouds (always); its
drawing in a real headless Chromium (Debian's `chromium`, driven by Playwright).

Only the browser tests skip where Playwright or Chromium is missing (CI installs both: `.ci/run`).
"""

import shutil
import socket
import time

import numpy as np
import pytest

from jaxzms import io
from jaxzms.cloud import shapes
from jaxzms.viewer import app as viewer
from oracles import ambiguous_balls, ball_zms, brute_zms, voxel_grid_dict
from tolerances import CENTROID_ATOL, ZMS_ARRAY_TEXT_ATOL, ZMS_ORACLE_ATOL

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
try:
    from playwright import sync_api as playwright
except ImportError:
    playwright = None
needs_browser = pytest.mark.skipif(
    playwright is None or CHROMIUM is None,
    reason="needs Playwright (pip install playwright) and Debian's chromium (apt-get install chromium)")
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


def _assert_zms_is_the_oracles(cloud, shift, count, radius, oracle=ball_zms):
    ref_shift, ref_count = oracle(cloud, radius)
    clear = ~ambiguous_balls(cloud, radius)
    assert clear.mean() > 0.99 and ref_count.mean() > 5, "balls should hold neighbours"
    np.testing.assert_array_equal(count[clear], ref_count[clear])
    np.testing.assert_allclose(shift[clear], ref_shift[clear], atol=ZMS_ORACLE_ATOL)


# ----------------------------------------------------------------------------- without a browser

def test_viewer_zms_and_its_sliders_match_the_oracles(rng):
    """A fresh cloud (not a power of two long: the viewer pads it; with rows it must drop):
    the shown ZMS is brute force's; moving the sliders recomputes it at the new rho on the
    voxelised cloud, which is the dict voxel grid's."""
    n = int(rng.integers(1200, 1500))
    cloud = np.concatenate([shapes.sphere(n // 2, 0.02, center=(0.4, 0.0, 0.03), seed=rng),
                            rng.uniform([0.38, -0.02, 0.0], [0.42, 0.02, 0.04], (n - n // 2, 3))])
    cloud = cloud.astype(np.float32)
    raw = cloud.copy()
    raw[rng.choice(n, 7, replace=False)] = np.nan
    finite = np.all(np.isfinite(raw), axis=1)
    steps = int(rng.integers(14, 21))  # rho 7 - 10 mm, in the sliders' 0.5 mm steps
    radius = steps / 2000
    app = viewer.ViewerApp(viewer.Source(raw, name="fresh"), radius=radius, port=_free_port(),
                           export_dir=None)
    try:
        np.testing.assert_array_equal(app.cloud, raw[finite])
        assert app.radius == radius and app.voxel_size == 0.0 and app.version == 1
        _assert_zms_is_the_oracles(app.cloud, app.shift, app.count, radius, oracle=brute_zms)
        leaf_steps, steps = int(rng.integers(2, 5)), steps + 4  # a 1 - 2 mm voxel grid; rho 2 mm more
        leaf, radius = leaf_steps / 2000, steps / 2000
        version = app.version
        app.gui_voxel.value = leaf_steps / 2
        app.gui_radius.value = steps / 2
        _wait(lambda: app.version > version and app.radius == radius and app.voxel_size == leaf,
              what="the sliders to recompute")
        ref = voxel_grid_dict(raw[finite], leaf)
        assert len(app.cloud) == len(ref) < len(raw[finite])
        keys = list(map(tuple, np.floor(app.cloud * (np.float32(1) / np.float32(leaf))).astype(np.int64)))
        assert set(keys) == set(ref)
        np.testing.assert_allclose(app.cloud, np.array([ref[k] for k in keys]), atol=CENTROID_ATOL, rtol=0)
        _assert_zms_is_the_oracles(app.cloud, app.shift, app.count, radius, oracle=brute_zms)
    finally:
        app.stop()


def test_load_source_reads_cloud_files_and_scan_folders(rng, tmp_path):
    pts = rng.uniform(-0.1, 0.1, (300, 3)).astype(np.float32)
    src = viewer.load_source(io.write_ply(tmp_path / "ball.ply", pts))
    assert src.name == "ball" and src.camera_poses is None and src.qpos is None
    np.testing.assert_array_equal(src.points, pts)
    # A scan's output folder: its cloud and, from results.npz, the views' poses, joints and size.
    scan = tmp_path / "scan_out"
    scan.mkdir()
    io.write_pcd(scan / "cloud.pcd", pts)
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, :3, 3] = rng.uniform(-1, 1, (3, 3))
    qpos = rng.uniform(-np.pi, np.pi, (3, 6))
    np.savez(scan / "results.npz", camera_poses=poses, qpos=qpos, depth=np.zeros((3, 240, 424), np.float32))
    (scan / "summary.json").write_text("{}")  # the completion marker a jaxzms run writes last
    src = viewer.load_source(scan)
    assert src.name == "scan_out" and src.intrinsics == (424, 240)
    np.testing.assert_array_equal(src.points, pts)
    np.testing.assert_array_equal(src.camera_poses, poses)
    np.testing.assert_array_equal(src.qpos, qpos)
    (scan / "results.npz").unlink()  # a cloud folder without the scan's context
    src = viewer.load_source(scan)
    assert src.camera_poses is None and src.intrinsics is None
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no cloud.pcd"):
        viewer.load_source(tmp_path / "empty")


# ----------------------------------------------------------------------------- in a browser

@pytest.mark.slow
@needs_browser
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
    _assert_zms_is_the_oracles(app.cloud, app.shift, app.count, 0.012)
    assert _until_changed(page, shown, 0.0005) > 0.0005, "the drawn ZMS layer did not change"
    page.close()


@pytest.mark.slow
@needs_browser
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


# ----------------------------------------------------------------------------- without a browser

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
    np.testing.assert_allclose(io.read_cloud(files["cloud"]), app.cloud, atol=0)
    np.testing.assert_allclose(io.read_zms_array(files["zms_array"]), app.shift, atol=ZMS_ARRAY_TEXT_ATOL)
    with pytest.raises(ValueError, match="no finite points"):
        viewer.ViewerApp(viewer.Source(np.full((4, 3), np.nan)), port=_free_port())
