"""Writing a processed cloud's results: the thesis's files plus npz and summary.json."""

from __future__ import annotations

import json
import platform
from pathlib import Path

import jax
import numpy as np

from jaxzms import io
from jaxzms.host import ZmsReport
from jaxzms.io._atomic import atomic_open


def environment() -> dict:
    """Versions and device, for summaries and benchmark tables."""
    dev = jax.devices()[0]
    return {
        "jax": jax.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "backend": jax.default_backend(),
        "device": getattr(dev, "device_kind", str(dev)),
        "device_count": jax.device_count(),
    }


def write_json(path, data: dict) -> Path:
    """Write JSON atomically (indent 2, sorted keys)."""
    with atomic_open(path, "w") as f:
        json.dump(data, f, indent=2, sort_keys=True, default=float)
        f.write("\n")
    return Path(path)


def write_zms_outputs(out_dir, cloud: np.ndarray, report: ZmsReport, summary: dict,
                      *, demo_index: int | None = None, extra_arrays: dict | None = None) -> dict[str, Path]:
    """Write cloud.pcd, zms_array.txt, zm_cloud.pcd, results.npz and summary.json into out_dir.

    Args:
      out_dir: folder (created).
      cloud: (N, 3) the processed cloud (after voxelisation), metres.
      report: its ZMS.
      summary: extra facts for summary.json (stage counts, timings, parameters).
      demo_index: also write zms_demo.pcd for this point (the thesis's demo cloud).
      extra_arrays: more arrays for results.npz (a scan's depth images, poses, joint angles).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    norm = report.norm.astype(np.float32)
    files = {
        "cloud": io.write_pcd(out / "cloud.pcd", cloud, extra={"zms_norm": norm}),
        "zms_array": io.write_zms_array(out / "zms_array.txt", report.shift),
        "zm_cloud": io.write_zm_cloud(out / "zm_cloud.pcd", cloud, report.moment),
        "npz": io.write_npz(out / "results.npz", points=cloud, shift=report.shift,
                            moment=report.moment, count=report.count, norm=norm,
                            radius=np.float32(report.radius), **(extra_arrays or {})),
    }
    if demo_index is not None:
        files["demo"] = io.write_zms_demo(out / "zms_demo.pcd", cloud, demo_index, report.radius,
                                          report.moment)
    stats = {
        "points": int(len(cloud)),
        "radius_m": report.radius,
        "max_nn": report.max_nn,
        "attempts": report.attempts,
        "ball_count": {"min": int(report.count.min(initial=0)), "mean": float(report.count.mean()) if len(cloud) else 0.0,
                       "max": int(report.count.max(initial=0))},
        "zms_norm_m": {"mean": float(norm.mean()) if len(norm) else 0.0,
                       "p95": float(np.percentile(norm, 95)) if len(norm) else 0.0,
                       "max": float(norm.max(initial=0.0))},
    }
    files["summary"] = write_json(out / "summary.json", {**summary, "zms": stats,
                                                         "files": {k: p.name for k, p in files.items()},
                                                         "environment": environment()})
    return files
