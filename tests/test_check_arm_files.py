"""experiments/check_arm_files.py, the independent (C MuJoCo) check of executed grasps: a row
made from `sim.kinematics`' chosen joints passes, the same row with one joint moved or with the
grasp recorded elsewhere fails, and one whose wrist is put under the bench fails."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from jaxzms.common.rotations import matrix_to_quat_xyzw
from jaxzms.sim import kinematics as kin
from jaxzms.sim.trial_world import TrialConfig

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "check_arm_files.py"
DOWN = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])


@pytest.fixture(scope="module")
def checker():
    spec = importlib.util.spec_from_file_location("check_arm_files", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, module.Workcell()


def _row(joints, rot):
    text = lambda v: " ".join(f"{x:.9f}" for x in v)  # noqa: E731
    return {"quat_xyzw": text(matrix_to_quat_xyzw(rot)), "joints_pregrasp_rad": text(joints[0]),
            "joints_grasp_rad": text(joints[1]), "joints_lift_rad": text(joints[2])}


def test_a_planned_grasp_passes_and_a_tampered_one_fails(checker):
    module, cell = checker
    trial = TrialConfig()
    grasp = np.array([0.45, 0.05, 0.03])
    check = kin.grasp_motion(grasp[None], DOWN[None], trial)
    joints = check.joints[0, list(kin.RECORDED_WAYPOINTS)]
    row = _row(joints, DOWN)
    assert module.check_row(cell, row, grasp, trial.lift_height, trial.pregrasp_distance) == []
    moved = joints.copy()
    moved[1, 2] += 0.01
    assert any("grasp: grasp centre" in w for w in
               module.check_row(cell, _row(moved, DOWN), grasp, trial.lift_height, trial.pregrasp_distance))
    assert module.check_row(cell, row, grasp + [0.001, 0, 0], trial.lift_height, trial.pregrasp_distance)


def test_a_wrist_under_the_bench_fails(checker):
    module, cell = checker
    side = np.stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], axis=1)
    grasp = np.array([0.5, 0.0, 0.02])
    q = kin.inverse(kin.tool0_of_grasp(grasp, side))
    q = q[np.isfinite(q).all(1)][0]  # any branch: the wrist is under the bench in each
    why = module.check_row(cell, _row(np.stack([q, q, q]), side), grasp, 0.0, 0.0)
    assert any("from the bench" in w for w in why)
