"""Scan trajectories: the thesis's joint poses (Appendix C) and an IK look-at alternative."""

from __future__ import annotations

import math

import numpy as np

from jaxzms.sim import scene as scn

HOME = np.array([0.0, -1.5, 1.5, -1.5, -1.5, 0.0])
SPAWN = np.array([0.0, -1.5, 1.6, -1.5, -1.5, 0.0])
THESIS_VIEWS = np.array([
    [1.2, -1.5, 1.5, -1.0, -2.3, 0.0],
    [0.0, -2.6, 1.8, -1.4, -1.5, 0.0],
    [-1.5, -1.4, 1.3, -0.8, -0.9, 0.0],
    [-0.6, -1.1, 0.4, -0.7, -1.2, 0.0],
    [0.0, -1.0, 0.3, -0.7, -1.5, 0.0],
    [0.5, -1.0, 0.3, -0.7, -1.9, 0.0],
])
"""The six capture poses; the thesis lists a 7th trailing 0 (a typo: a UR5 has 6 joints)."""


def thesis_sequence() -> np.ndarray:
    """(8, 6) home, poses 1-6, home: the robot's path; depth is captured at rows 1-6."""
    return np.concatenate([HOME[None], THESIS_VIEWS, HOME[None]])


def look_at_views(model, target, *, n: int = 6, distance: float = 0.4, elevation_deg: float = 50.0,
                  start_deg: float = 90.0, iters: int = 200) -> np.ndarray:
    """(n, 6) joint poses whose camera looks at `target` (base_link) from n azimuths 360/n apart.

    Each view sits `distance` from the target at the given elevation; damped least squares on
    C MuJoCo's site Jacobian solves position and the optical axis direction, starting from
    the thesis's home pose. Azimuths start at `start_deg` (0 = +x of base_link) and avoid the
    robot's own base behind the target.
    """
    import mujoco

    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "camera_depth_optical_frame")
    target_w = np.asarray(target, float) + scn.BASE_IN_WORLD
    out, q = [], HOME.copy()
    elev = math.radians(elevation_deg)
    for k in range(n):
        az = math.radians(start_deg + 360.0 * k / n)
        offset = np.array([math.cos(az) * math.cos(elev), math.sin(az) * math.cos(elev), math.sin(elev)])
        want_pos = target_w + distance * offset
        want_z = -offset
        for _ in range(iters):
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            pos = data.site_xpos[site]
            z = data.site_xmat[site].reshape(3, 3)[:, 2]
            jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
            mujoco.mj_jacSite(model, data, jp, jr, site)
            err = np.concatenate([want_pos - pos, np.cross(z, want_z)])
            if np.linalg.norm(err) < 1e-6:
                break
            jac = np.vstack([jp, jr])
            q = q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err)
        out.append(q.copy())
    return np.asarray(out)
