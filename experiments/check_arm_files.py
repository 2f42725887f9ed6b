"""Check every executed grasp in trials.csv / attempts.csv files with C MuJoCo, independently of
`jaxzms.sim.kinematics` (issue 37): the recorded joints, set on the workcell model's UR5, must put
the 2F-85's grasp centre (0.156 m along tool0's z) on the recorded grasp and its axes on the
recorded quaternion, lie within the joint limits, and keep every arm geom (and the camera
housing) at least 1 cm from the bench box (`mujoco.mj_geomDistance`, MuJoCo's own distance
between the capsules and the box) at pre-grasp, grasp and lift.

Rows without joints (not arm-tested, or no grasp) are counted apart. Prints a table; exits 1 if
any recorded grasp fails.

Usage:
  python experiments/check_arm_files.py OUT_DIR [OUT_DIR ...]   # every attempts.csv / trials.csv below
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from jaxzms.common.rotations import quat_xyzw_to_matrix  # noqa: E402
from jaxzms.sim import scene as scn  # noqa: E402

FLANGE_TO_GRASP = 0.156
CLEARANCE = 0.01
POSITION_TOL = 1e-4  # the bar: 0.1 mm
ANGLE_TOL_DEG = 0.05


class Workcell:
    """The workcell model (no objects) with MuJoCo's forward kinematics and geom distances."""

    def __init__(self):
        import mujoco

        self.mj = mujoco
        self.model = mujoco.MjModel.from_xml_string(scn.mjcf([]))
        self.data = mujoco.MjData(self.model)
        self.adr = [self.model.joint(n).qposadr[0] for n in scn.UR5_JOINTS]
        self.tool0 = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "tool0")
        self.bench = self.model.geom("bench").id
        names = [f"{n}_geom" for n in scn.UR5_LINKS[1:]] + ["d435_housing"]
        self.arm = [self.model.geom(n).id for n in names]

    def pose(self, q):
        """(grasp centre (3,) base_link, tool0 rotation (3, 3), least arm-bench distance, m)."""
        self.data.qpos[self.adr] = q
        self.mj.mj_kinematics(self.model, self.data)
        self.mj.mj_comPos(self.model, self.data)
        rot = self.data.site_xmat[self.tool0].reshape(3, 3).copy()
        centre = self.data.site_xpos[self.tool0] - scn.BASE_IN_WORLD + FLANGE_TO_GRASP * rot[:, 2]
        fromto = np.zeros(6)
        gap = min(self.mj.mj_geomDistance(self.model, self.data, g, self.bench, 1.0, fromto)
                  for g in self.arm)
        return centre, rot, gap


def check_row(cell: Workcell, row: dict, grasp_xyz, lift: float, pregrasp: float) -> list[str]:
    """Why the row's grasp fails the check ([] where it passes)."""
    why = []
    q = {w: np.array([float(v) for v in row[f"joints_{w}_rad"].split()])
         for w in ("pregrasp", "grasp", "lift")}
    want = quat_xyzw_to_matrix([float(v) for v in row["quat_xyzw"].split()])
    approach = want[:, 2]
    targets = {"pregrasp": grasp_xyz - pregrasp * approach, "grasp": grasp_xyz,
               "lift": grasp_xyz + np.array([0.0, 0.0, lift])}
    for w, joints in q.items():
        if np.any(np.abs(joints) > 2 * math.pi + 1e-9):
            why.append(f"{w}: a joint beyond +-2 pi")
        centre, rot, gap = cell.pose(joints)
        if np.linalg.norm(centre - targets[w]) > POSITION_TOL:
            why.append(f"{w}: grasp centre {np.linalg.norm(centre - targets[w]) * 1e3:.3f} mm off")
        angle = math.degrees(math.acos(np.clip(rot[:, 2] @ approach, -1, 1)))
        closing = abs(rot[:, 0] @ want[:, 0])  # the fingers are alike: either sign
        if angle > ANGLE_TOL_DEG or closing < math.cos(math.radians(ANGLE_TOL_DEG)):
            why.append(f"{w}: axes off by {angle:.3f} deg")
        if gap < CLEARANCE - 1e-9:
            why.append(f"{w}: an arm geom {gap * 1e3:.1f} mm from the bench")
    return why


def rows_of(path: Path):
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if path.name == "attempts.csv":
                xyz = [row.get(k, "") for k in ("grasp_x_m", "grasp_y_m", "grasp_z_m")]
            else:
                if row.get("trial", "0") != "0":  # noisy trials move the executed pose: check trial 0
                    continue
                xyz = [row.get(k, "") for k in ("x", "y", "z")]
            yield row, xyz


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--lift", type=float, default=0.20, help="the trials' lift_height, m")
    ap.add_argument("--pregrasp", type=float, default=0.10, help="the trials' pregrasp_distance, m")
    args = ap.parse_args(argv)
    cell = Workcell()
    checked, untested, failed = 0, 0, []
    files = sorted(p for f in args.folders for name in ("attempts.csv", "trials.csv") for p in f.rglob(name))
    for path in files:
        for row, xyz in rows_of(path):
            if not row.get("joints_grasp_rad") or not all(xyz) or "nan" in xyz:
                untested += bool(all(xyz) and "nan" not in xyz)
                continue
            checked += 1
            why = check_row(cell, row, np.array([float(v) for v in xyz]), args.lift, args.pregrasp)
            if why:
                failed.append(f"{path}: {row.get('attempt', row.get('rank'))}: {'; '.join(why)}")
    print(f"| files | grasps checked | passed | failed | executed without joints |\n|---|---|---|---|---|\n"
          f"| {len(files)} | {checked} | {checked - len(failed)} | {len(failed)} | {untested} |")
    for line in failed[:50]:
        print(line)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
