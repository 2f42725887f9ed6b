"""Scan trajectories: the thesis's joint poses (Appendix C) and an IK look-at alternative."""

from __future__ import annotations

import math

import numpy as np

from jaxzms.sim import scene as scn

HOME = np.array([0.0, -1.5, 1.5, -1.5, -1.5, 0.0])
THESIS_VIEWS = np.array([
    [1.2, -1.5, 1.5, -1.0, -2.3, 0.0],
    [0.0, -2.6, 1.8, -1.4, -1.5, 0.0],
    [-1.5, -1.4, 1.3, -0.8, -0.9, 0.0],
    [-0.6, -1.1, 0.4, -0.7, -1.2, 0.0],
    [0.0, -1.0, 0.3, -0.7, -1.5, 0.0],
    [0.5, -1.0, 0.3, -0.7, -1.9, 0.0],
])
"""The six capture poses; the thesis lists a 7th trailing 0 (a typo: a UR5 has 6 joints)."""


def _solve_view(model, data, site, q, want_pos, want_z, iters):
    """Damped least squares on position and optical axis; returns (q, residual)."""
    import mujoco

    err = np.full(6, np.inf)
    for _ in range(iters):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        pos = data.site_xpos[site]
        z = data.site_xmat[site].reshape(3, 3)[:, 2]
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, jr, site)
        err = np.concatenate([want_pos - pos, np.cross(z, want_z)])
        if np.linalg.norm(err) < 1e-7:
            break
        jac = np.vstack([jp, jr])
        q = q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err)
    return q, float(np.linalg.norm(err))


def _visible_objects(model, q) -> int:
    """Object pixels in a coarse 64 x 48 view (occlusion by the robot counts against it)."""
    from jaxzms.kernels.camera import Intrinsics
    from jaxzms.sim import render

    _, geom = render.depth_mujoco(model, q[None], Intrinsics.from_fov(64, 48, 73.0, 58.0), with_geom=True)
    return int(np.isin(geom, np.flatnonzero(model.geom_group == 2)).sum())


LOOK_AT_VIEWS = 6
"""Views of the look-at trajectory by default."""


def look_at_views(
    model,
    target,
    *,
    n: int = LOOK_AT_VIEWS,
    distance: float = 0.4,
    elevation_deg: float = 50.0,
    start_deg: float = 90.0,
    iters: int = 300,
) -> np.ndarray:
    """(n, 6) joint poses whose camera looks at `target` (base_link) from n azimuths 360/n apart.

    Each view sits `distance` from the target at the given elevation. Damped least squares on
    C MuJoCo's site Jacobian solves position and optical axis from several seeds (home, the
    previous view, the thesis's poses); of the converged solutions the one whose camera sees
    the most object pixels (the arm can occlude) is kept. Azimuths start at `start_deg`
    (0 = +x of base_link).
    """
    import mujoco

    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "camera_depth_optical_frame")
    target_w = np.asarray(target, float) + scn.BASE_IN_WORLD
    out = []
    elev = math.radians(elevation_deg)
    for k in range(n):
        az = math.radians(start_deg + 360.0 * k / n)
        offset = np.array([math.cos(az) * math.cos(elev), math.sin(az) * math.cos(elev), math.sin(elev)])
        seeds = [HOME] + ([out[-1]] if out else []) + list(THESIS_VIEWS)
        best, best_seen = None, -1
        for seed in seeds:
            q, residual = _solve_view(
                model, data, site, np.array(seed, float), target_w + distance * offset, -offset, iters
            )
            if residual > 1e-5:
                continue
            seen = _visible_objects(model, q)
            if seen > best_seen:
                best, best_seen = q, seen
        if best is None:
            raise ValueError(f"look-at view {k + 1}: no IK solution at azimuth {math.degrees(az):.0f} deg")
        out.append(best)
    return np.asarray(out)


__all__ = ["HOME", "LOOK_AT_VIEWS", "THESIS_VIEWS", "look_at_views"]
