"""Every rotation conversion of jaxzms, on the host (NumPy), in one convention: quaternions are
scalar-first (w, x, y, z), as MuJoCo and viser store them, and act on column vectors.

ROS's (x, y, z, w) order appears only at the edges (grasps.json, tf messages, pose files), by
`wxyz_of_xyzw` / `xyzw_of_wxyz` around these functions. Matrix -> quaternion and axis-angle are
MuJoCo's own functions (`mju_mat2Quat`, `mju_axisAngle2Quat`, `mju_quat2Mat`), so a pose handed
to the physics is the one MuJoCo would compute itself.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np


def quat_to_matrix(quat) -> np.ndarray:
    """(3, 3) rotation of a quaternion (w, x, y, z), normalised here (ValueError if zero)."""
    n = float(np.linalg.norm(np.asarray(quat, float)))
    if not n > 0:
        raise ValueError("zero quaternion")
    w, x, y, z = np.asarray(quat, float) / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(rotation) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z) of a (3, 3) rotation (MuJoCo's `mju_mat2Quat`, which the
    trials have always handed the physics; for a float32 rotation that is orthonormal only to
    ~1e-7 it differs from Shepperd's formula by up to ~1e-7 in each component)."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rotation, float).ravel())
    return q


def axis_angle_to_matrix(axis, angle: float) -> np.ndarray:
    """(3, 3) rotation by `angle` radians about the unit `axis` (MuJoCo's conversions)."""
    q, r = np.zeros(4), np.zeros(9)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float), float(angle))
    mujoco.mju_quat2Mat(r, q)
    return r.reshape(3, 3)


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product a * b of (w, x, y, z) quaternions (MuJoCo's mju_mulQuat)."""
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, float), np.asarray(b, float))
    return out


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF rpy (R = Rz(yaw) Ry(pitch) Rx(roll)) -> quaternion (w, x, y, z)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def random_quat(rng: np.random.Generator) -> np.ndarray:
    """(4,) a uniformly random unit quaternion (w, x, y, z)."""
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def slerp(q0, q1, a: float) -> np.ndarray:
    """Spherical interpolation from q0 (a = 0) to q1 (a = 1) along the shorter arc (normalised
    inputs; a near-parallel pair is interpolated linearly). Either quaternion order works, the
    same for both arguments."""
    q0, q1 = q0 / np.linalg.norm(q0), q1 / np.linalg.norm(q1)
    d = float(q0 @ q1)
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + a * (q1 - q0)
        return q / np.linalg.norm(q)
    th = math.acos(d)
    return (math.sin((1 - a) * th) * q0 + math.sin(a * th) * q1) / math.sin(th)


def wxyz_of_xyzw(q) -> np.ndarray:
    """ROS order (x, y, z, w) -> (w, x, y, z)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([w, x, y, z])


def xyzw_of_wxyz(q) -> np.ndarray:
    """(w, x, y, z) -> ROS order (x, y, z, w), with w >= 0 (one sign for each rotation)."""
    w, x, y, z = (float(v) for v in q)
    out = np.array([x, y, z, w])
    return out if w >= 0 else -out


def quat_xyzw_to_matrix(q) -> np.ndarray:
    """(3, 3) rotation of a ROS-order quaternion (x, y, z, w)."""
    return quat_to_matrix(wxyz_of_xyzw(q))


def matrix_to_quat_xyzw(rotation) -> np.ndarray:
    """ROS-order unit quaternion (x, y, z, w), w >= 0, of a (3, 3) rotation."""
    return xyzw_of_wxyz(matrix_to_quat(rotation))


__all__ = [
    "axis_angle_to_matrix", "matrix_to_quat", "matrix_to_quat_xyzw", "quat_mul", "quat_to_matrix",
    "quat_xyzw_to_matrix", "random_quat", "rpy_to_quat", "slerp", "wxyz_of_xyzw", "xyzw_of_wxyz"
]
