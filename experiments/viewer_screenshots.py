"""Screenshots of the viewer (`jaxzms view`) on the can and the clutter scans, for the README.

Runs a scan per scene, starts the viewer on loopback, opens it in headless Chromium (Debian's
`chromium` via Playwright) and saves the canvas.

Usage:
  python experiments/viewer_screenshots.py
Writes experiments/results/viewer_{soda_can,clutter}.png.
"""

import shutil
import time

from _common import RESULTS

from jaxzms.cloud import pipeline
from jaxzms.sim import scan, scene_registry
from jaxzms.viewer import app as viewer

if __name__ == "__main__":
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=chromium,
            headless=True,
            args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
        )
        for name in ("soda_can", "clutter"):
            cfg = pipeline.CloudConfig()
            views = scan.render_views([scene_registry.named_scene(name, layout="grid")], cfg)
            res, _ = pipeline.run_scan_clouds(views.depth, views.poses, 0.002, 0.008, cfg)
            n = int(res.count[0])
            src = viewer.Source(
                res.points[0][:n],
                name=name,
                camera_poses=views.poses[0],
                qpos=views.qpos,
                intrinsics=(640, 480),
            )
            app = viewer.ViewerApp(src, radius=0.008, port=8123)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(app.url())
            page.wait_for_selector("canvas", timeout=60000)
            time.sleep(6.0)
            RESULTS.mkdir(exist_ok=True)
            page.screenshot(path=str(RESULTS / f"viewer_{name}.png"))
            print(f"wrote {RESULTS / f'viewer_{name}.png'} ({n:,} points)")
            page.close()
            app.stop()
        browser.close()
