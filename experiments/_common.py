"""Shared helpers of the experiment scripts: scan a named scene into an assembled cloud."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from jaxzms import Intrinsics  # noqa: E402
from jaxzms.cloud import pipeline
from jaxzms.io.atomic import atomic_open  # noqa: E402
from jaxzms.sim import scan, scene_registry  # noqa: E402

RESULTS = Path(__file__).parent / "results"


def save_results(stem: str, lines: list[str], fig=None, dpi: int = 110) -> None:
    """Write `lines` to results/<stem>.md (and `fig`, laid out, to results/<stem>.png), each
    atomically, then print the table."""
    if fig is not None:
        fig.tight_layout()
        with atomic_open(RESULTS / f"{stem}.png", "wb") as f:
            fig.savefig(f, format="png", dpi=dpi)
    with atomic_open(RESULTS / f"{stem}.md", "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


def named_cloud(name: str, voxel_size: float, resolution=(640, 480), seed: int = 0) -> np.ndarray:
    """(N, 3) assembled, voxelised cloud (rho = 2 x voxel) of a named scene in base_link (thesis
    poses; clutter upright and apart), by the library's one scan function `sim.scan.scan_cloud`."""
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(*resolution))
    sc = scene_registry.named_scene(name, seed=seed, layout="grid")
    return scan.scan_cloud(sc, cfg, pipeline.ZmsConfig(voxel_size, 2 * voxel_size))[1]
