"""Writing a processed cloud's results: the thesis's files plus npz and summary.json."""

from __future__ import annotations

import dataclasses
import platform
from pathlib import Path

import jax
import numpy as np

from jaxzms import io
from jaxzms.cloud.drivers import ZmsReport
from jaxzms.io import folders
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
    """Write cloud.pcd, zms_array.txt, zm_cloud.pcd, results.npz and summary.json into out_dir,
    as one folder: complete or not there (`io.folders.staged_folder`: written beside, swapped in
    whole; summary.json last, the completion marker that readers check).

    Rows the ZMS did not use (`report.valid` False: NaN / inf coordinates) are left out of every
    file and statistic.

    Args:
      out_dir: folder (created, or replaced whole if it holds only jaxzms outputs).
      cloud: (N, 3) the processed cloud (after voxelisation), metres.
      report: its ZMS.
      summary: extra facts for summary.json (stage counts, timings, parameters).
      demo_index: also write zms_demo.pcd for this point (the thesis's demo cloud).
      extra_arrays: more arrays for results.npz (a scan's depth images, poses, joint angles).

    Returns:
      {kind: path} of the files written, in out_dir.

    Raises:
      ValueError: nothing to write (no valid row), or ZMS rows that are not finite.
    """
    out = Path(out_dir)
    cloud, report = _usable(out, np.asarray(cloud, np.float32), report)
    with folders.staged_folder(out) as staging:
        files = _zms_files(staging, cloud, report, demo_index, extra_arrays)
        files["summary"] = write_json(
            staging / folders.SUMMARY,
            {
                **summary,
                "zms": _zms_stats(cloud, report),
                "files": {k: p.name for k, p in files.items()},
                "environment": environment(),
            },
        )
    return {k: out / p.name for k, p in files.items()}


def _usable(out: Path, cloud: np.ndarray, report: ZmsReport) -> tuple[np.ndarray, ZmsReport]:
    """The rows of a cloud and its ZMS that the ZMS used; refuses nothing or non-finite."""
    keep = np.asarray(report.valid, bool) & np.all(np.isfinite(cloud), axis=1)
    if not keep.all():
        cloud = cloud[keep]
        report = dataclasses.replace(report, shift=report.shift[keep], moment=report.moment[keep],
                                     count=report.count[keep], valid=report.valid[keep])
    if not len(cloud):
        raise ValueError(f"{out}: nothing to write: the cloud has no valid points")
    if not (np.all(np.isfinite(report.shift)) and np.all(np.isfinite(report.moment))):
        raise ValueError(f"{out}: the ZMS has non-finite rows (a bad radius?): nothing written")
    return cloud, report


def _zms_files(folder: Path, cloud, report: ZmsReport, demo_index, extra_arrays) -> dict[str, Path]:
    norm = report.norm.astype(np.float32)
    files = {
        "cloud": io.write_pcd(folder / folders.CLOUD, cloud, extra={"zms_norm": norm}),
        "zms_array": io.write_zms_array(folder / "zms_array.txt", report.shift),
        "zm_cloud": io.write_zm_cloud(folder / "zm_cloud.pcd", cloud, report.moment),
        "npz": io.write_npz(folder / "results.npz", points=cloud, shift=report.shift,
                            moment=report.moment, count=report.count, norm=norm,
                            radius=np.float32(report.radius), **(extra_arrays or {})),
    }
    if demo_index is not None:
        files["demo"] = io.write_zms_demo(folder / "zms_demo.pcd", cloud, demo_index, report.radius,
                                          report.moment)
    return files


def _zms_stats(cloud, report: ZmsReport) -> dict:
    # Over the valid points only: an invalid row's count is 0 and its shift zero. (A min with
    # NumPy's initial=0 is 0 whatever the counts.)
    count, norm = report.count[report.valid], report.norm[report.valid]
    return {
        "points": int(len(cloud)),
        "radius_m": report.radius,
        "cell_capacity": report.cell_capacity,
        "attempts": report.attempts,
        "ball_count": {
            "min": int(count.min()) if len(count) else 0,
            "mean": float(count.mean()) if len(count) else 0.0,
            "max": int(count.max(initial=0)),
        },
        "zms_norm_m": {
            "mean": float(norm.mean()) if len(norm) else 0.0,
            "p95": float(np.percentile(norm, 95)) if len(norm) else 0.0,
            "max": float(norm.max(initial=0.0)),
        },
    }


def write_worlds_summary(folder, worlds: list[str], extra: dict | None = None) -> Path:
    """summary.json of a folder of world_NNN/ output folders (a multi-world scan), listing them:
    the folder's completion marker, written after them."""
    folder = Path(folder)
    return write_json(folder / folders.SUMMARY, {**(extra or {}), "worlds": worlds,
                                                 "files": {w: w for w in worlds},
                                                 "environment": environment()})


def scan_summary(
    cloud, w: int, info, params, config, *, top: dict, parameters: dict, per_view: list[dict], timings: dict,
    inputs: dict | None = None,
) -> dict:
    """summary.json of one world of a `ScanCloud` (what `jaxzms scan` and `jaxzms cloud` write).

    Args:
      cloud: ScanCloud (NumPy) with a leading world axis; w: the world.
      info: the pipeline's RunInfo; params: ZmsConfig; config: CloudConfig.
      top: entries first in the file (the scene and its objects, or the capture's kind).
      parameters: the command's own parameters, beside the cloud construction's.
      per_view: one dict per view of what only the command knows (joint angles, file names).
      timings: seconds of the command's own stages, beside compile and pipeline.
      inputs: what went in before the first stage (`input_counts`): {"pixels", "returns"} of
        depth images, or {"rows"} of point views; sets `points_dropped`' first entries.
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
    after = {
        "depth": int(vc[0].sum()),
        "z_crop": int(vc[1].sum()),
        "view_voxel": int(vc[2].sum()),
        "assembled": int(stage[0]),
        "x_crop": int(stage[1]),
        "voxel": int(cloud.count[w]),
    }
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
            "fusion": config.fusion_json(),
        },
        "per_view": views,
        "input": inputs or {},
        "points_after_stage": after,
        "points_dropped": _dropped(after, inputs or {}),
        "capacities": info.capacities.to_json(),
        "timings_s": {**timings, "compile": info.compile_s, "pipeline_all_worlds": info.run_s},
    }


def input_counts(extras: dict, rows: int | None = None) -> dict:
    """What entered a world's pipeline: {"pixels", "returns" (finite and > 0)} of its depth
    images (`extras["depth"]`), or {"rows"} of point views (`rows`, all rows NaN ones included)."""
    if "depth" in extras:
        depth = np.asarray(extras["depth"])
        return {"pixels": int(depth.size), "returns": int(np.sum(np.isfinite(depth) & (depth > 0)))}
    return {} if rows is None else {"rows": int(rows)}


def _dropped(after: dict, inputs: dict) -> dict:
    """Points each filtering stage dropped (the voxel grids merge, they do not drop)."""
    dropped = {}
    if "returns" in inputs:
        dropped["no_return"] = inputs["pixels"] - inputs["returns"]
        dropped["near_far"] = inputs["returns"] - after["depth"]
    elif "rows" in inputs:
        dropped["invalid"] = inputs["rows"] - after["depth"]
    dropped["z_crop"] = after["depth"] - after["z_crop"]
    dropped["x_crop"] = after["assembled"] - after["x_crop"]
    return dropped


def empty_reason(summary: dict, depth=None) -> str | None:
    """Why a world's cloud is empty, naming the stage that dropped its last points (None when
    it has points).

    Args:
      summary: its `scan_summary`.
      depth: its (V, H, W) depth images, metres, where it came from depth (for the hint on
        units and cut-offs).
    """
    after, p = summary["points_after_stage"], summary["parameters"]
    if after["voxel"] > 0:
        return None
    if after["depth"] == 0:
        if depth is None:
            return "no points: the clouds have no finite points"
        return _depth_reason(np.asarray(depth), p)
    if after["z_crop"] == 0:
        lo, hi = p["z_crop_m"]
        return (f"no points left after the z crop [{lo:g}, {hi:g}] m (base_link z; the bench top is z = 0): "
                f"none of the {after['depth']:,} points from the views is in it: are the poses "
                "camera_depth_optical_frame -> base_link, in metres? (--z-crop sets the range)")
    if after["x_crop"] == 0:
        lo, hi = p["x_crop_m"]
        return (f"no points left after the x crop [{lo:g}, {hi:g}] m (base_link x): none of the "
                f"{after['assembled']:,} assembled points is in it (--x-crop sets the range)")
    return f"no points left after the voxel grid at {p['voxel_size_m']:g} m"


def _depth_reason(depth: np.ndarray, p: dict) -> str:
    near, far = p["near_m"], p["far_m"]
    cut = f"no points left after the near/far cut-off [{near:g}, {far:g}] m"
    returns = depth[np.isfinite(depth) & (depth > 0)]
    if not len(returns):
        return f"{cut}: the depth images have no returns (every pixel 0 or NaN)"
    med = float(np.median(returns))
    span = f"[{returns.min():.4g}, {returns.max():.4g}] m (median {med:.4g} m)"
    said = f"{cut}: the depth returns lie in {span}"
    scale = p.get("depth_scale")
    units = f"depth_scale {scale:g} makes each 16-bit unit {scale:g} m" if scale else "wrong depth units?"
    if med > far:
        return (f"{said}: {units}: are the images in millimetres? RealSense's depth_scale is 0.001 "
                "(--depth-scale, or depth_scale in the intrinsics JSON); --far raises the far limit")
    return (f"{said}: nearer than the near limit: --near lowers it" +
            (f" ({units}: too small a depth_scale?)" if scale else ""))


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
    input_rows: int | None = None,
) -> dict[str, Path]:
    """Write world `w` of a `ScanCloud` (cloud.pcd, zms_array.txt, zm_cloud.pcd, results.npz with
    `extras` and the per-view counts, summary.json from `scan_summary`) into `target`, as one
    folder (`write_zms_outputs`).

    `input_rows`: the rows of point views before the pipeline (NaN rows included), for
    summary.json's points_dropped (depth images count their pixels from `extras["depth"]`).

    Raises:
      ValueError: the world's cloud is empty (`empty_reason` says which stage left nothing);
        nothing is written.
    """
    n = int(cloud.count[w])
    summary = scan_summary(cloud, w, info, params, config, top=top, parameters=parameters, per_view=per_view,
                           timings=timings, inputs=input_counts(extras, input_rows))
    reason = empty_reason(summary, extras.get("depth"))
    if reason is not None:
        where = f"world {w} ({top['scene']}): " if len(cloud.count) > 1 and "scene" in top else ""
        raise ValueError(where + reason)
    report = ZmsReport(
        cloud.zms.shift[w][:n],
        cloud.zms.moment[w][:n],
        cloud.zms.count[w][:n],
        np.ones(n, bool),
        params.radius,
        info.capacities.cell_capacity,
        info.attempts,
    )
    return write_zms_outputs(
        target,
        cloud.points[w][:n],
        report,
        summary,
        extra_arrays={**extras, "view_counts": cloud.view_counts[w]},
    )


__all__ = [
    "empty_reason", "environment", "input_counts", "scan_summary", "write_scan_world",
    "write_worlds_summary", "write_zms_outputs"
]
