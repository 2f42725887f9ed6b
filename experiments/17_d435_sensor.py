"""Beyond the thesis: what the D435 sensor model (`jaxzms.sim.sensor`) does to a scan.

The soda can and one 15-object clutter world (grid layout, seed 0) are scanned (thesis poses,
640 x 480, voxel 1 mm, rho 8 mm) through the ideal sensor, through `SensorConfig.d435()`, and
through the D435 with exact poses (its pose error off), to tell the pose error's share from the
depth effects'. For each: points in the cloud, the share of them more than 3 mm from every
object's true surface (bench and stray points), invalid pixels of the six views by cause
(renderer's no return; the sensor's stereo shadow, left invalid band and dropout; then depth
out of [near, far]), flying pixels, the RMS depth error against the ideal depth on pixels valid
in both (all of them; without the flying pixels; on the objects only), and each view's
registration error: the
RMS over its object pixels (true z > 5 mm) of the distance between a point placed with the
reported pose and with the true pose.

Measured (CPU, 2026-12, results/d435_sensor.md has the whole table): the can's cloud grows from
18,545 points (ideal) to 427,959 with the D435 (116,102 with exact poses), 96 % of them more
than 3 mm from the can: the bench top leaks through the thesis's 2 mm pass-through, since
sigma_z on a bench 0.3-5 m away (median 0.5-0.8 m) is 0.3-90 mm, and a view's 0.3 degree tilt
lifts its far side by millimetres (experiment 08 saw the noise half of this: 117,512 points at
sigma_d 0.08). The clutter grows
from 215,486 to 596,533 (69 % off the surfaces). Over the six views 8,218 (can) / 23,013
(clutter) pixels fall in stereo shadow, ~91,000 in the left invalid band (fx b / z pixels: 36 to
108 at 0.6-0.2 m), 17,539 drop out (1 %), none leave [0.2, 10] m; flying pixels (12,873 /
22,672) make the RMS depth error 35 mm, 7.7 mm without them (the far bench), 1.2 / 1.5 mm on
the objects; the views' object points are misregistered by 3.4-6.1 mm RMS. A filter or fusion
stage (a bench plane fit instead of the fixed 2 mm crop, edge and outlier removal, TSDF) is what
a D435 scan needs before the voxel grid; that is a later task.

Usage:
  python experiments/17_d435_sensor.py
Writes experiments/results/d435_sensor.md.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from _common import save_results
from scipy.spatial import cKDTree

from jaxzms import Intrinsics, deproject_depth, transform_points
from jaxzms.cloud import pipeline
from jaxzms.sim import scan, scene_registry
from jaxzms.sim.sensor import SensorConfig

SCENES = ("soda_can", "clutter")
SENSORS = {"ideal": SensorConfig.ideal(), "d435": SensorConfig.d435(),
           "d435, exact poses": dataclasses.replace(SensorConfig.d435(), pose_sigma=0.0, pose_sigma_rad=0.0)}
OFF_SURFACE_M = 0.003
OBJECT_Z_M = 0.005
SEED = 0


def registration_mm(depth, true_poses, reported, k: Intrinsics, cfg: pipeline.CloudConfig) -> list[float]:
    """Per view: RMS distance (mm) between its object points (true z > OBJECT_Z_M inside the x
    crop) placed by the reported and by the true pose."""
    pts, valid = (np.asarray(a) for a in deproject_depth(depth, k, depth_min=cfg.depth_min,
                                                         depth_max=cfg.depth_max))
    a, b = np.asarray(transform_points(pts, true_poses)), np.asarray(transform_points(pts, reported))
    valid = valid & (a[..., 2] > OBJECT_Z_M) & (a[..., 0] >= cfg.x_crop[0]) & (a[..., 0] <= cfg.x_crop[1])
    moved = np.sum((a - b) ** 2, -1)
    return [float(np.sqrt(np.mean(moved[v][valid[v]]))) * 1e3 for v in range(len(depth))]


def row(name: str, label: str, views: scan.ScanViews, truth: cKDTree, cfg: pipeline.CloudConfig) -> str:
    sensor = SENSORS[label]
    reading = scan.read_sensor(views, cfg, sensor, seed=SEED)
    sensed = scan.sense_views(views, cfg, sensor, seed=SEED)
    out, _ = pipeline.run_scan_clouds(sensed.depth, sensed.poses, 0.001, 0.008, cfg, seed=SEED)
    n = int(out.count[0])
    off = float(np.mean(truth.query(out.points[0][:n])[0] > OFF_SURFACE_M)) if n else 0.0
    ideal, depth = views.depth[0], np.asarray(reading.depth[0])
    returns = ideal > 0
    band = np.asarray(reading.band[0])
    shadow = np.asarray(reading.shadow[0]) & ~band
    dropped = np.asarray(reading.dropout[0])
    has = depth > 0
    out_of_range = has & ((depth < cfg.depth_min) | (depth > cfg.depth_max))
    both = has & returns & ~out_of_range
    pts, _ = deproject_depth(ideal, cfg.intrinsics)
    on_object = (np.asarray(transform_points(pts, views.poses[0]))[..., 2] > OBJECT_Z_M).reshape(ideal.shape)
    err = depth - ideal
    steady = both & ~np.asarray(reading.flying[0])
    rms = [float(np.sqrt(np.mean(err[m] ** 2))) * 1e3 for m in (both, steady, steady & on_object)]
    reg = registration_mm(depth, views.poses[0], np.asarray(reading.poses[0]), cfg.intrinsics, cfg)
    return (f"| {name} | {label} | {n:,} | {off:.1%} | {int((~returns).sum()):,} | {int(shadow.sum()):,} | "
            f"{int(band.sum()):,} | {int(dropped.sum()):,} | {int(out_of_range.sum()):,} | "
            f"{int(np.asarray(reading.flying[0]).sum()):,} | {rms[0]:.2f} | {rms[1]:.2f} | {rms[2]:.3f} | "
            f"{' / '.join(f'{r:.2f}' for r in reg)} |")


if __name__ == "__main__":
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(640, 480))
    d435 = SensorConfig.d435()
    lines = [
        f"Thesis poses, 640 x 480 (fx = {cfg.intrinsics.fx:.1f} px), voxel 1 mm, rho 8 mm, near "
        f"{cfg.depth_min} m, sensor seed {SEED}. d435: {d435.to_json()}.",
        "Pixels are counted over the six views (6 x 307,200); 'shadow' excludes pixels also in the "
        f"left band; 'off surface': cloud points more than {OFF_SURFACE_M * 1e3:g} mm from every object's "
        "true surface; RMS depth error against the ideal depth on pixels valid in both (all; those "
        f"that did not fly; those of them on objects, true z > {OBJECT_Z_M * 1e3:g} mm in base_link: the "
        "bench reaches metres away, where sigma_z grows as z^2); registration: RMS displacement of each "
        "view's object points, placed by the reported vs the true pose.",
        "",
        "| scene | sensor | points | off surface | no return | shadow | left band | dropout | out of range | flying | RMS depth error (mm) | without flying (mm) | on objects, without flying (mm) | registration per view (mm) |",  # noqa: E501 (a table row)
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in SCENES:
        sc = scene_registry.named_scene(name, seed=SEED, layout="grid")
        views = scan.render_views([sc], cfg)
        truth = cKDTree(sc.object_surface(40000, seed=0))
        for label in SENSORS:
            lines.append(row(name, label, views, truth, cfg))
            print(lines[-1], flush=True)
    save_results("d435_sensor", lines)
