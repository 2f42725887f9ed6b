"""Writing a processed cloud's results: the thesis's files plus npz and summary.json."""

from __future__ import annotations

import platform
from pathlib import Path

import jax
import numpy as np

from jaxzms import io
from jaxzms.host import ZmsReport
from jaxzms.io.atomic import write_json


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
        "cell_capacity": report.cell_capacity,
        "attempts": report.attempts,
        "ball_count": {
            "min": int(report.count.min(initial=0)),
            "mean": float(report.count.mean()) if len(cloud) else 0.0,
            "max": int(report.count.max(initial=0)),
        },
        "zms_norm_m": {
            "mean": float(norm.mean()) if len(norm) else 0.0,
            "p95": float(np.percentile(norm, 95)) if len(norm) else 0.0,
            "max": float(norm.max(initial=0.0)),
        },
    }
    files["summary"] = write_json(
        out / "summary.json",
        {
            **summary,
            "zms": stats,
            "files": {k: p.name for k, p in files.items()},
            "environment": environment(),
        },
    )
    return files


def scan_summary(
    cloud, w: int, info, params, config, *, top: dict, parameters: dict, per_view: list[dict], timings: dict
) -> dict:
    """summary.json of one world of a `ScanCloud` (what `jaxzms scan` and `jaxzms cloud` write).

    Args:
      cloud: ScanCloud (NumPy) with a leading world axis; w: the world.
      info: the pipeline's RunInfo; params: ZmsParams; config: CloudConfig.
      top: entries first in the file (the scene and its objects, or the capture's kind).
      parameters: the command's own parameters, beside the cloud construction's.
      per_view: one dict per view of what only the command knows (joint angles, file names).
      timings: seconds of the command's own stages, beside compile and pipeline.
    """
    vc = cloud.view_counts[w]
    stage = cloud.stage_counts[w]
    views = [
        {
            "view": v + 1,
            "depth_points": int(vc[0, v]),
            "after_z_crop": int(vc[1, v]),
            "after_view_voxel": int(vc[2, v]),
            "after_x_crop": int(vc[3, v]),
            **per_view[v],
        }
        for v in range(vc.shape[1])
    ]
    return {
        **top,
        "parameters": {
            **parameters,
            "voxel_size_m": params.voxel_size,
            "radius_m": params.radius,
            "near_m": config.depth_min,
            "far_m": config.depth_max,
            "noise_px": config.noise_px,
            "view_voxel_m": config.view_voxel,
            "z_crop_m": config.z_crop,
            "x_crop_m": config.x_crop,
        },
        "per_view": views,
        "points_after_stage": {
            "depth": int(vc[0].sum()),
            "z_crop": int(vc[1].sum()),
            "view_voxel": int(vc[2].sum()),
            "assembled": int(stage[0]),
            "x_crop": int(stage[1]),
            "voxel": int(cloud.count[w]),
        },
        "capacities": info.capacities.to_json(),
        "timings_s": {**timings, "compile": info.compile_s, "pipeline_all_worlds": info.run_s},
    }


def write_scan_world(
    target,
    cloud,
    w: int,
    info,
    params,
    config,
    *,
    top: dict,
    parameters: dict,
    per_view: list[dict],
    timings: dict,
    extras: dict,
) -> dict[str, Path]:
    """Write world `w` of a `ScanCloud` (cloud.pcd, zms_array.txt, zm_cloud.pcd, results.npz with
    `extras` and the per-view counts, summary.json from `scan_summary`) into `target`."""
    n = int(cloud.count[w])
    report = ZmsReport(
        cloud.zms.shift[w][:n],
        cloud.zms.moment[w][:n],
        cloud.zms.count[w][:n],
        np.ones(n, bool),
        params.radius,
        info.capacities.cell_capacity,
        info.attempts,
    )
    summary = scan_summary(
        cloud, w, info, params, config, top=top, parameters=parameters, per_view=per_view, timings=timings
    )
    return write_zms_outputs(
        target,
        cloud.points[w][:n],
        report,
        summary,
        extra_arrays={**extras, "view_counts": cloud.view_counts[w]},
    )
