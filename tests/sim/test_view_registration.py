"""View-to-view registration (`kernels.view_align.register_views`) on a rendered scan whose
views carry the D435 preset's pose error alone: known answer, the true poses."""

import dataclasses

import jax
import numpy as np
import pytest

from jaxzms.cloud import pipeline
from jaxzms.kernels import bench, view_align
from jaxzms.sim import scan, scene_registry
from jaxzms.sim.sensor import SensorConfig

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]


def planar_spread(poses, true, point):
    """Each view's x, y error at `point` after the views' common error is taken out, metres."""
    rel = poses @ np.linalg.inv(true)
    p = np.einsum("vij,j->vi", rel[:, :3, :3], point) + rel[:, :3, 3] - point
    return np.linalg.norm(p[:, :2] - p[:, :2].mean(0), axis=-1)


@pytest.fixture(scope="module")
def scanned():
    """A tuning part (never reported on), its six views rendered once."""
    mesh = ROOT / "scenes/unseen/tune/part_020.obj"
    sc = scene_registry.resting_scene("part_020", mesh_file=mesh, pose="drop")
    config = pipeline.CloudConfig(fusion="tsdf")
    return scan.render_views([sc], config), config


@pytest.mark.parametrize("seed", [0, 1])
def test_registration_shrinks_the_views_pose_disagreement(scanned, seed):
    views, config = scanned
    pose_only = dataclasses.replace(SensorConfig.ideal(), pose_sigma=0.0015, pose_sigma_rad=np.radians(0.3))
    seen = scan.sense_views(views, config, pose_only, seed=seed)
    depth, true = seen.depth[0], seen.true_poses[0].astype(np.float64)
    t = config.tsdf
    levelled, _ = bench.align_to_bench(depth, seen.poses[0], config.intrinsics)
    fn = jax.jit(lambda d, p: view_align.register_views(d, p, config.intrinsics, t.grid(), trunc=t.trunc))
    poses, info = fn(depth, levelled)
    pivot = np.asarray(info.pivot, np.float64)
    before = planar_spread(np.asarray(levelled, np.float64), true, pivot)
    after = planar_spread(np.asarray(poses, np.float64), true, pivot)
    # the bench leaves x, y as reported (~2 mm apart); the registration takes most of it out
    assert np.sqrt(np.mean(before**2)) > 1.2e-3
    assert np.sqrt(np.mean(after**2)) < 0.5 * np.sqrt(np.mean(before**2)), (before, after)
    np.testing.assert_allclose(np.asarray(info.correction).mean(0), 0.0, atol=2e-5)  # the views' mean frame
    assert np.abs(np.asarray(poses)[:, 2, 3] - np.asarray(levelled)[:, 2, 3]).max() < 1e-6  # heights stay

    exact, _ = fn(depth, true.astype(np.float32))
    assert planar_spread(np.asarray(exact, np.float64), true, pivot).max() < 0.6e-3  # exact poses stay close
