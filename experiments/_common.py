"""Shared helpers of the experiment scripts: scan a named scene into an assembled cloud."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from jaxzms import Intrinsics, pipeline  # noqa: E402
from jaxzms.sim import scan, scene  # noqa: E402

RESULTS = Path(__file__).parent / "results"


def scan_cloud(name: str, voxel_size: float, resolution=(640, 480), seed: int = 0) -> np.ndarray:
    """(N, 3) assembled, voxelised cloud of a named scene in base_link (thesis poses)."""
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(*resolution))
    s = scene.clutter(15, seed) if name == "clutter" else scene.single(name)
    views = scan.render_views([s], cfg)
    out, _ = pipeline.run_scan_clouds(views.depth, views.poses, voxel_size, 2 * voxel_size, cfg)
    return out.points[0][: int(out.count[0])]
