"""Scanning scenes: render the views of many worlds, then run the batched cloud pipeline."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from jaxzms import pipeline
from jaxzms.sim import render
from jaxzms.sim import scene as scn
from jaxzms.sim import trajectory

MIN_OBJECT_PIXELS = 200
"""A view that sees fewer object pixels than this does not see the object region."""


@dataclasses.dataclass
class ScanViews:
    """Rendered views of several worlds.

    Attributes:
      depth: (B, V, H, W) float32 z-depth, metres.
      poses: (B, V, 4, 4) optical -> base_link.
      qpos: (V, 6) or (B, V, 6) joint poses.
      object_pixels: (B, V) pixels whose ray hit an object.
      render_s: wall time of the rendering.
    """

    depth: np.ndarray
    poses: np.ndarray
    qpos: np.ndarray
    object_pixels: np.ndarray
    render_s: float


def view_poses(model, scene: scn.Scene, kind: str) -> np.ndarray:
    """(V, 6) capture poses: 'thesis' (Appendix C) or 'look-at' (IK, six views 60 degrees apart)."""
    if kind == "thesis":
        return trajectory.THESIS_VIEWS.copy()
    if kind == "look-at":
        centre = np.mean([[o.xy[0], o.xy[1], 0.05] for o in scene.objects], axis=0) if scene.objects else [0.4, 0, 0.05]
        return trajectory.look_at_views(model, centre)
    raise ValueError(f"trajectory must be 'thesis' or 'look-at', got {kind!r}")


def render_views(scenes: list[scn.Scene], config: pipeline.CloudConfig, kind: str = "thesis",
                 *, progress: bool = False) -> ScanViews:
    """Render every scene's views with C MuJoCo rays (the CPU path); a progress bar if asked."""
    from rich.progress import track

    t0 = time.perf_counter()
    depth, poses, qposes, obj = [], [], [], []
    for s in track(scenes, description="rendering", disable=not progress, transient=True):
        model = s.model()
        q = view_poses(model, s, kind)
        d, g = render.depth_mujoco(model, q, config.intrinsics, with_geom=True)
        object_geoms = np.flatnonzero(model.geom_group == 2)
        depth.append(d)
        poses.append(render.camera_poses(model, q))
        qposes.append(q)
        obj.append(np.isin(g, object_geoms).sum(axis=(1, 2)))
    return ScanViews(np.stack(depth), np.stack(poses), np.stack(qposes), np.stack(obj), time.perf_counter() - t0)
