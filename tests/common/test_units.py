"""Unit and frame warnings (jaxzms.common.units.implausible): a cloud in millimetres, a radius or voxel
larger than the cloud, a cloud below the bench; and none for a plausible cloud."""

import warnings

import numpy as np
import pytest

import jaxzms
from jaxzms import grasping as grasp
from jaxzms.common.units import UnitsWarning, implausible


def test_a_cloud_in_millimetres_warns_and_one_in_metres_does_not(rng):
    metres = jaxzms.cloud.shapes.sphere(2000, 0.05, seed=rng)
    with pytest.warns(UnitsWarning, match="millimetres"):
        mm = jaxzms.zms(metres * 1000, 8.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitsWarning)
        rep = jaxzms.zms(metres, 0.008)
    np.testing.assert_array_equal(mm.count, rep.count)  # the same cloud, scaled: same balls


def test_a_radius_or_voxel_larger_than_the_cloud_warns(rng):
    pts = rng.uniform(0, 0.1, (500, 3))
    assert any("radius 8 m is larger than the cloud" in t for t in implausible(pts, radius=8.0))
    assert any("every voxel holds" in t for t in implausible(pts, voxel_size=0.5))
    assert implausible(pts, radius=0.01, voxel_size=0.002) == []
    with pytest.warns(UnitsWarning, match="every ball holds the whole cloud"):
        jaxzms.normals(pts[:50], 8.0)


def test_a_cloud_below_the_bench_warns_before_grasping(rng):
    can = jaxzms.cloud.shapes.cylinder(2000, seed=rng)  # standing on z = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitsWarning)
        grasp.prepare_cloud(can + [0.4, 0.0, 0.0], grasp.GraspConfig())
    flipped = can * [1.0, 1.0, -1.0]  # z down
    with pytest.warns(UnitsWarning, match="below the bench"):
        grasp.prepare_cloud(flipped, grasp.GraspConfig())
    assert implausible(can + [0.0, 0.0, 0.3], bench_z=0.0) == []
    assert implausible(np.full((4, 3), np.nan)) == []
