"""Real captures in: depth images with intrinsics and poses, ROS 1 / ROS 2 bags, cloud lists.

Everything here turns recordings into what the scan pipeline already takes: depth views
(V, H, W) in metres with intrinsics and camera_depth_optical_frame -> base_link poses, or point
views (V, P, 3) already in base_link. No ROS installation is needed: bags are read with the
pure-Python `rosbags` library (ROS 1 .bag, ROS 2 folders or .db3/.mcap, RealSense Viewer .bag;
`jaxzms.io.bags`).

Every reader raises ValueError naming the file, topic or frame that is wrong.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from jaxzms.common.rotations import quat_xyzw_to_matrix
from jaxzms.kernels.camera import Intrinsics


@dataclasses.dataclass
class DepthViews:
    """Depth views of one scene.

    Attributes:
      depth: (V, H, W) float32 z-depth, metres (0 or NaN: no return).
      poses: (V, 4, 4) float64 camera_depth_optical_frame -> base frame.
      intrinsics: the depth camera's pinhole model.
      sources: (V,) where each view came from (file or topic@stamp).
    """

    depth: np.ndarray
    poses: np.ndarray
    intrinsics: Intrinsics
    sources: list


# ----------------------------------------------------------------------------- intrinsics

def read_intrinsics(path) -> tuple[Intrinsics, float | None]:
    """Intrinsics JSON: {fx, fy, cx, cy, width, height[, depth_scale]} or RealSense's layout
    ({width, height, ppx, ppy, fx, fy, model, coeffs}, as pyrealsense2's rs2_intrinsics or
    `rs-enumerate-devices -c` give it; optionally nested under "depth").

    Returns (Intrinsics, depth_scale in metres per unit or None)."""
    path = Path(path)
    doc = read_json(path, "intrinsics")
    if isinstance(doc, dict) and "depth" in doc and isinstance(doc["depth"], dict):
        doc = {**doc["depth"], **{k: v for k, v in doc.items() if k == "depth_scale"}}
    if not isinstance(doc, dict):
        raise ValueError(
            f"{path}: expected a JSON object with fx, fy, cx (or ppx), cy (or ppy), width, height"
        )
    cx = doc.get("cx", doc.get("ppx"))
    cy = doc.get("cy", doc.get("ppy"))
    missing = [
        k
        for k, v in (
            ("fx", doc.get("fx")),
            ("fy", doc.get("fy")),
            ("cx/ppx", cx),
            ("cy/ppy", cy),
            ("width", doc.get("width")),
            ("height", doc.get("height")),
        )
        if v is None
    ]
    if missing:
        raise ValueError(f"{path}: intrinsics lack {', '.join(missing)}")
    try:
        k = Intrinsics(
            width=int(doc["width"]),
            height=int(doc["height"]),
            fx=float(doc["fx"]),
            fy=float(doc["fy"]),
            cx=float(cx),
            cy=float(cy),
        )
        scale = doc.get("depth_scale")
        scale = None if scale is None else float(scale)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: intrinsics must be numbers ({err})") from None
    if not all(math.isfinite(v) and v > 0 for v in (k.fx, k.fy)) or k.width < 1 or k.height < 1:
        raise ValueError(f"{path}: intrinsics must have fx, fy > 0 and a positive image size")
    if scale is not None and not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"{path}: depth_scale must be finite and > 0 (metres per unit), got {scale}")
    return k, scale


def read_json(path, what: str):
    """A JSON document, with errors that name the file and, for bad JSON, the line and column.

    Args:
      path: the file.
      what: what it holds, for the messages ("poses", "intrinsics").
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ValueError(f"{path}: {what} file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: cannot read the {what} file ({err})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        where = f"{path}: line {err.lineno} column {err.colno}"
        raise ValueError(f"{where}: not valid JSON ({err.msg})") from None


def write_intrinsics(path, intrinsics: Intrinsics, depth_scale: float | None = None) -> Path:
    """Write the intrinsics JSON `read_intrinsics` reads."""
    from jaxzms.io.atomic import write_json

    doc = {
        "fx": intrinsics.fx,
        "fy": intrinsics.fy,
        "cx": intrinsics.cx,
        "cy": intrinsics.cy,
        "width": intrinsics.width,
        "height": intrinsics.height,
    }
    if depth_scale is not None:
        doc["depth_scale"] = depth_scale
    return write_json(path, doc)


# ----------------------------------------------------------------------------- depth images


def read_depth_image(path, depth_scale: float | None) -> np.ndarray:
    """(H, W) float32 metres from a 16-bit PNG / TIFF (units x depth_scale) or a float32 .npy /
    .tiff already in metres. 8-bit images and integer images without a depth_scale are refused
    (their units are unknown)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: depth image not found")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        arr = np.load(path)
    elif suffix in (".png", ".tif", ".tiff"):
        from PIL import Image

        with Image.open(path) as im:
            if im.mode in ("L", "P", "RGB", "RGBA", "1"):
                raise ValueError(
                    f"{path}: {im.mode} image: depth must be 16-bit (units x depth_scale) "
                    "or float32 metres, not 8-bit or colour"
                )
            arr = np.array(im)
    else:
        raise ValueError(f"{path}: unknown depth image type {suffix!r} (use .png, .tif/.tiff or .npy)")
    if arr.ndim != 2:
        raise ValueError(f"{path}: depth must be one channel (H, W), got shape {arr.shape}")
    if np.issubdtype(arr.dtype, np.floating):
        return arr.astype(np.float32)
    if np.issubdtype(arr.dtype, np.integer):
        if depth_scale is None:
            raise ValueError(
                f"{path}: integer depth ({arr.dtype}) in unknown units: give depth_scale "
                "(metres per unit; RealSense's default is 0.001) in the intrinsics JSON or --depth-scale"
            )
        return (arr.astype(np.float64) * depth_scale).astype(np.float32)
    raise ValueError(f"{path}: unsupported depth dtype {arr.dtype}")


def write_depth_png(path, depth: np.ndarray, depth_scale: float) -> Path:
    """Write metres as a 16-bit PNG of round(depth / depth_scale) (0 where no return)."""
    from PIL import Image

    from jaxzms.io.atomic import atomic_open

    d = np.nan_to_num(np.asarray(depth, np.float64), nan=0.0, posinf=0.0)
    units = np.rint(d / depth_scale)
    if units.max(initial=0) > 65535:
        raise ValueError(f"depth up to {d.max():.3f} m does not fit 16 bits at {depth_scale} m per unit")
    with atomic_open(path, "wb") as f:
        Image.fromarray(units.astype(np.uint16)).save(f, format="PNG")
    return Path(path)


def quantize_depth(depth: np.ndarray, depth_scale: float) -> np.ndarray:
    """What a sensor with this depth unit reports: round(depth / scale) * scale, float32."""
    d = np.nan_to_num(np.asarray(depth, np.float64), nan=0.0, posinf=0.0)
    return (np.rint(d / depth_scale) * depth_scale).astype(np.float32)


# ----------------------------------------------------------------------------- poses


def _pose_from_row(row, where: str) -> np.ndarray:
    try:
        vals = [float(v) for v in row]
    except (TypeError, ValueError):
        raise ValueError(f"{where}: a pose must be numbers, got {list(row)!r:.80}") from None
    if len(vals) == 16:
        t = np.array(vals).reshape(4, 4)
    elif len(vals) == 7:
        t = np.eye(4)
        t[:3, :3] = quat_xyzw_to_matrix(vals[3:])
        t[:3, 3] = vals[:3]
    else:
        raise ValueError(
            f"{where}: a pose is 16 numbers (a row-major 4x4) or 7 (x y z qx qy qz qw), got {len(vals)}"
        )
    if (
        not np.all(np.isfinite(t))
        or not np.allclose(t[3], [0, 0, 0, 1])
        or not np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-4)
    ):
        raise ValueError(f"{where}: not a rigid 4x4 transform")
    return t


def read_poses(path) -> np.ndarray:
    """(V, 4, 4) camera -> base poses from JSON (a list of 4x4 lists or {"poses": [...]}) or CSV
    (one pose per row: 16 numbers row-major, or x y z qx qy qz qw; a header row is skipped)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: poses file not found")
    if path.suffix.lower() == ".json":
        doc = read_json(path, "poses")
        rows = doc["poses"] if isinstance(doc, dict) and "poses" in doc else doc
        if not isinstance(rows, list) or not rows:
            raise ValueError(f"{path}: expected a non-empty list of 4x4 poses (or {{\"poses\": [...]}})")
        return np.stack([_pose_from_row(_flat(r, f"{path} pose {i}"), f"{path} pose {i}")
                         for i, r in enumerate(rows)])
    rows = _csv_rows(path)
    if not rows:
        raise ValueError(f"{path}: no poses in the file")
    return np.stack([_pose_from_row(r, f"{path} row {i + 1}") for i, (_, r) in enumerate(rows)])


def _flat(value, where: str) -> list:
    """A JSON pose (nested lists of numbers) as one flat list."""
    try:
        return np.asarray(value, dtype=float).ravel().tolist()
    except (TypeError, ValueError):
        raise ValueError(f"{where}: a pose must be a 4x4 list of numbers or 7 numbers, got "
                         f"{value!r:.80}") from None


def _csv_rows(path: Path) -> list[tuple[int, list[str]]]:
    """(line number, cells) of a CSV file's data rows: blank and '#' lines and a header row
    (a first row that is not numbers) skipped."""
    try:
        with open(path, newline="") as f:
            reader = csv.reader(f)
            rows = [(reader.line_num, r) for r in reader if r and not r[0].strip().startswith("#")]
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise ValueError(f"{path}: cannot read it as CSV ({err})") from None
    if rows and not _is_number(rows[0][1][0]):
        rows = rows[1:]
    return rows


def read_joints(path) -> np.ndarray:
    """(V, 6) UR5 joint angles (radians) per view from CSV (a header row is skipped) or JSON."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: joints file not found")
    if path.suffix.lower() == ".json":
        doc = read_json(path, "joints")
        try:
            q = np.asarray(doc.get("joints") if isinstance(doc, dict) else doc, float)
        except (TypeError, ValueError):
            raise ValueError(f"{path}: expected a list of 6 joint angles per view (or {{\"joints\": "
                             "[...]}), in radians") from None
    else:
        table = []
        for line, r in _csv_rows(path):
            try:
                table.append([float(v) for v in r])
            except ValueError:
                raise ValueError(f"{path} line {line}: joint angles must be numbers, got {r!r:.80}") from None
            if len(r) != 6:
                raise ValueError(f"{path} line {line}: expected 6 joint angles, got {len(r)}")
        q = np.asarray(table).reshape(-1, 6)
    if q.ndim != 2 or q.shape[1] != 6:
        raise ValueError(f"{path}: expected 6 joint angles per view, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{path}: joint angles must be finite")
    return q


JOINT_NAMES = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
"""The UR5's joints, in the columns of joints.csv (`write_joints`, `read_joints`)."""


def write_joints(path, joints) -> Path:
    """(V, 6) UR5 joint angles (radians) per view as joints.csv (what `read_joints` reads),
    atomically, every digit kept."""
    from jaxzms.io.atomic import atomic_open

    with atomic_open(path, "w") as f:
        f.write(",".join(JOINT_NAMES) + "\n")
        for q in np.asarray(joints, float).reshape(-1, 6):
            f.write(",".join(f"{x:.17g}" for x in q) + "\n")
    return Path(path)


def write_poses(path, poses: np.ndarray) -> Path:
    """Write (V, 4, 4) poses as the JSON `read_poses` reads."""
    from jaxzms.io.atomic import write_json

    return write_json(
        path, {"frame": "camera_depth_optical_frame -> base_link", "poses": np.asarray(poses, float).tolist()}
    )


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_depth_views(
    depth_files,
    intrinsics_file,
    *,
    poses_file=None,
    joints_file=None,
    depth_scale: float | None = None,
    pose_from_joints=None,
) -> DepthViews:
    """Depth images + intrinsics + one pose per view -> DepthViews. Checks that every image
    matches the intrinsics' size.

    Args:
      poses_file: camera -> base poses, one per image (`read_poses`); or
      joints_file: joint angles, one row per image (`read_joints`), posed by
        `pose_from_joints` ((V, J) angles -> (V, 4, 4) poses: the robot's kinematics, e.g.
        `jaxzms.sim.scan.camera_poses_from_joints` for the workcell's UR5 and D435).
    """
    k, scale = read_intrinsics(intrinsics_file)
    scale = depth_scale if depth_scale is not None else scale
    files = [Path(p) for p in depth_files]
    if not files:
        raise ValueError("no depth images given")
    depth = []
    for f in files:
        d = read_depth_image(f, scale)
        if d.shape != (k.height, k.width):
            raise ValueError(
                f"{f}: image is {d.shape[1]} x {d.shape[0]} but {intrinsics_file} says {k.width} x {k.height}"
            )
        depth.append(d)
    if (poses_file is None) == (joints_file is None):
        raise ValueError("give exactly one of a poses file or a joints file")
    if poses_file is not None:
        poses = read_poses(poses_file)
    elif pose_from_joints is None:
        raise ValueError("a joints file needs the robot's kinematics (pose_from_joints)")
    else:
        poses = np.asarray(pose_from_joints(read_joints(joints_file)), np.float64)
    if len(poses) != len(files):
        raise ValueError(f"{len(files)} depth images but {len(poses)} poses in {poses_file or joints_file}")
    return DepthViews(np.stack(depth), poses, k, [str(f) for f in files])


# ----------------------------------------------------------------------------- clouds


def read_point_views(files) -> list[np.ndarray]:
    """Clouds already in one frame (.pcd, .ply, .npy, .xyz): one view each."""
    from jaxzms import io

    views = []
    for f in files:
        try:
            views.append(io.read_cloud(f))
        except (OSError, ValueError) as err:
            raise ValueError(f"{f}: {err}") from None
    if not views:
        raise ValueError("no cloud files given")
    return views


def pad_views(views: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(V, P, 3) points and (V, P) mask, P a power of two >= the largest view."""
    from jaxzms.common.compile import next_pow2

    p = next_pow2(max(16, max(len(v) for v in views)))
    pts = np.zeros((len(views), p, 3), np.float32)
    valid = np.zeros((len(views), p), bool)
    for i, v in enumerate(views):
        v = np.asarray(v, np.float32)
        ok = np.all(np.isfinite(v), axis=1)
        pts[i, : len(v)] = np.where(ok[:, None], v, 0.0)
        valid[i, : len(v)] = ok
    return pts, valid


__all__ = [
    "DepthViews", "pad_views", "quantize_depth", "read_depth_image",
    "read_depth_views", "read_intrinsics", "read_joints", "read_json", "read_point_views", "read_poses",
    "write_depth_png", "write_intrinsics", "write_poses"
]
