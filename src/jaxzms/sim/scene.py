"""The simulated workcell as MJCF: bench, UR5 (its DH kinematics), D435 on tool0, objects.

Frames as in the thesis's ROS setup (its Appendix C and ROS ur_description): `world`; the
bench, a 2 x 1 x 1 m box centred at (0.5, 0, 0.5), top at z = 1; `base_link` at world
(0, 0, 1); the UR5's DH base frame `base` turned by pi about z from `base_link` (as ROS
ur_description does); `tool0` = DH frame 6; the
D435 `camera_link` on tool0 at xyz (0, -0.07, 0.01), rpy (0, -1.55, -1.55); and
`camera_depth_optical_frame` (z forward, x right, y down) at rpy (-pi/2, 0, -pi/2) from it.

Geom groups: 0 bench, 1 robot, 2 objects, 3 camera housing (rays skip group 3). No geom
collides (contype = conaffinity = 0): the scan needs kinematics and rays, not contacts.
"""

from __future__ import annotations

import atexit
import dataclasses
import math
import os
import re
import secrets
import shutil
import tempfile
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from jaxzms.common.rotations import quat_to_matrix, rpy_to_quat
from jaxzms.io.folders import process_alive
from jaxzms.sim import meshes

# UR5 (not UR5e) standard DH parameters, metres / radians (Universal Robots' published DH table).
UR5_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
UR5_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
UR5_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
UR5_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
UR5_LINKS = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
LINK_RADIUS = (0.06, 0.054, 0.045, 0.04, 0.04, 0.035)

BASE_IN_WORLD = np.array([0.0, 0.0, 1.0])
CAMERA_MOUNT_XYZ = (0.0, -0.07, 0.01)
CAMERA_MOUNT_RPY = (0.0, -1.55, -1.55)
OPTICAL_RPY = (-math.pi / 2, 0.0, -math.pi / 2)

BENCH_CENTRE = np.array([0.5, 0.0, 0.5])
"""World centre of the bench box, metres: the one definition of the bench (every model, the
viewer and the pools' parking place read it)."""
BENCH_HALF = np.array([1.0, 0.5, 0.5])
"""Half extents of the bench box, metres."""
BENCH_TOP_Z = float(BENCH_CENTRE[2] + BENCH_HALF[2])
"""World height of the bench top, metres."""
FLOOR_HALF = 4.0
"""Half size of the floor plane at world z = 0 under the bench, metres: the views' rays past
the bench's edges return it, so the space beyond an edge is seen free where it lies in a view's
frustum (as a room's floor lets a real camera see it); the clouds' z crop drops its points."""
SINGLE_OBJECT_XY = (0.4, 0.0)  # world
CLUTTER_REGION = ((0.3, 0.8), (-0.4, 0.4))  # world x, y
BENCH_XY = tuple((float(c - h), float(c + h)) for c, h in zip(BENCH_CENTRE[:2], BENCH_HALF[:2]))
"""World x and y extent of the bench top (the box of `mjcf`), metres."""

SCENE_GROUPS = (1, 1, 1, 0, 0, 0)
"""Geom groups that rays see: bench, robot, objects (not the camera's own housing)."""


def _fmt(values) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def _exact(values) -> str:
    """Numbers as the shortest text that reads back as the same float64 (object poses: a pool
    model's qpos and a scene's own model then place an object bit for bit alike)."""
    return " ".join(repr(float(v)) for v in values)


def _attr(value) -> str:
    """A value as the text of a double-quoted XML attribute (quotes, &, < and > escaped): a
    user's file name or object label may hold any of them."""
    return escape(str(value), {'"': "&quot;"})


@dataclasses.dataclass(frozen=True)
class PlacedObject:
    """A mesh on the bench, upright (xy and yaw) or in any 6-DoF pose (settled clutter).

    The mesh's own frame (its origin at the bottom centre of a library mesh) sits at world
    (x, y, BENCH_TOP_Z + z), turned by `quat` when given, else by `yaw` about the vertical.

    Attributes:
      name: object name (a key of `meshes.OBJECTS`) or a label for a user mesh.
      mesh_file: OBJ or STL file, metres, resting on z = 0.
      xy: position of the mesh origin over the bench top, world frame, metres.
      yaw: rotation about the vertical, radians (the orientation when `quat` is None).
      footprint: radius of the object's bounding circle about its origin in the bench plane,
        metres (for non-overlap).
      z: height of the mesh origin above the bench top, metres (0: standing on it).
      quat: world orientation (w, x, y, z), any non-zero norm (normalised where used); None:
        `yaw` about the vertical.
    """

    name: str
    mesh_file: Path
    xy: tuple[float, float]
    yaw: float = 0.0
    footprint: float = 0.05
    z: float = 0.0
    quat: tuple[float, float, float, float] | None = None

    def __post_init__(self):
        values = [*self.xy, self.yaw, self.z, *(self.quat or ())]
        if len(self.xy) != 2 or not all(math.isfinite(v) for v in values):
            raise ValueError(f"object {self.name!r}: xy, yaw, z and quat must be finite, xy two values")
        if self.quat is not None and (len(self.quat) != 4 or math.hypot(*self.quat) < 1e-9):
            raise ValueError(f"object {self.name!r}: quat must be 4 values (w, x, y, z) of non-zero norm")

    @property
    def position(self) -> np.ndarray:
        """(3,) world position of the mesh origin, metres."""
        return np.array([self.xy[0], self.xy[1], BENCH_TOP_Z + self.z])

    @property
    def orientation(self) -> np.ndarray:
        """(4,) unit world quaternion (w, x, y, z)."""
        if self.quat is None:
            return np.array([math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2)])
        q = np.asarray(self.quat, float)
        return q / np.linalg.norm(q)

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) mesh frame -> world rotation."""
        return quat_to_matrix(self.orientation)

    def world_vertices(self, vertices) -> np.ndarray:
        """(V, 3) mesh-frame vertices (metres) moved to this pose, world frame."""
        return np.asarray(vertices, float) @ self.rotation.T + self.position

    def to_json(self) -> dict:
        """The pose as summary.json lists it: name, xy_world_m, yaw_rad, and the full pose
        position_world_m (the mesh origin) and quat_wxyz (world)."""
        return {"name": self.name, "xy_world_m": [float(v) for v in self.xy], "yaw_rad": float(self.yaw),
                "position_world_m": self.position.tolist(), "quat_wxyz": self.orientation.tolist()}

    @classmethod
    def from_json(cls, entry: dict, mesh_file: Path) -> PlacedObject:
        """The object a `to_json` entry describes (an entry without the full pose: upright)."""
        xy = tuple(float(v) for v in entry["xy_world_m"])
        if "position_world_m" not in entry:
            return cls(entry["name"], Path(mesh_file), xy, float(entry.get("yaw_rad", 0.0)),
                       footprint_radius(mesh_file))
        pos = [float(v) for v in entry["position_world_m"]]
        quat = tuple(float(v) for v in entry["quat_wxyz"])
        return cls(entry["name"], Path(mesh_file), (pos[0], pos[1]), float(entry.get("yaw_rad", 0.0)),
                   footprint_radius(mesh_file), z=pos[2] - BENCH_TOP_Z, quat=quat)


def _geom(name, kind, group, material, **attrs) -> str:
    extra = " ".join(f'{k}="{_attr(v)}"' for k, v in attrs.items())
    return (
        f'<geom name="{_attr(name)}" type="{kind}" group="{group}" material="{material}" '
        f'contype="0" conaffinity="0" {extra}/>'
    )


def _link_geom(i: int) -> str:
    """A capsule from link i's origin to the next DH origin (a, 0, d) in its own frame."""
    end = np.array([UR5_A[i], 0.0, UR5_D[i]])
    if np.linalg.norm(end) < 1e-6:
        return _geom(f"{UR5_LINKS[i]}_geom", "sphere", 1, "robot", size=f"{LINK_RADIUS[i]}")
    return _geom(
        f"{UR5_LINKS[i]}_geom", "capsule", 1, "robot", size=f"{LINK_RADIUS[i]}", fromto=f"0 0 0 {_fmt(end)}"
    )


def _arm_xml() -> str:
    """Nested bodies, one per DH joint: body i rotates about its z, then steps Tz(d) Tx(a) Rx(alpha)."""
    close = []
    parts = []
    pos, quat = np.zeros(3), np.array([1.0, 0, 0, 0])
    for i in range(6):
        parts.append(f'<body name="{UR5_LINKS[i]}" pos="{_fmt(pos)}" quat="{_fmt(quat)}">')
        parts.append(f'<joint name="{UR5_JOINTS[i]}" type="hinge" axis="0 0 1" range="-6.2832 6.2832"/>')
        parts.append(_link_geom(i))
        close.append("</body>")
        pos = np.array([UR5_A[i], 0.0, UR5_D[i]])
        quat = np.array([math.cos(UR5_ALPHA[i] / 2), math.sin(UR5_ALPHA[i] / 2), 0, 0])
    # tool0 = DH frame 6, with the camera.
    parts.append(f'<body name="tool0" pos="{_fmt(pos)}" quat="{_fmt(quat)}">')
    parts.append('<site name="tool0" size="0.005"/>')
    parts.append(
        f'<body name="camera_link" pos="{_fmt(CAMERA_MOUNT_XYZ)}" '
        f'quat="{_fmt(rpy_to_quat(*CAMERA_MOUNT_RPY))}">'
    )
    parts.append(_geom("d435_housing", "box", 3, "camera", size="0.0125 0.045 0.0125", pos="-0.013 0 0"))
    parts.append(f'<body name="camera_depth_optical_frame" quat="{_fmt(rpy_to_quat(*OPTICAL_RPY))}">')
    parts.append('<site name="camera_depth_optical_frame" size="0.005"/>')
    # A MuJoCo camera looks along its -z with y up: the optical frame turned by pi about x.
    parts.append('<camera name="d435_depth" quat="0 1 0 0" fovy="58"/>')
    parts.append("</body></body></body>")
    return "\n".join(parts + close[::-1])


def mjcf(objects: list[PlacedObject], relative_to: Path | None = None, *, free: bool = False) -> str:
    """The workcell's MJCF text with the given objects on the bench.

    Mesh paths are absolute, or relative to the folder `relative_to` (for saved files).
    Objects of one mesh file share one mesh asset. With `free`, every object body gets a free
    joint `object_K_free` (qpos0 = its pose), after the arm's six joints: a pool of worlds.
    """

    def mesh_path(o):
        path = o.mesh_file.resolve()
        if relative_to is not None:
            return os.path.relpath(path, Path(relative_to).resolve())
        return str(path)

    files = list(dict.fromkeys(mesh_path(o) for o in objects))  # one asset per distinct file
    assets = "\n".join(
        f'<mesh name="mesh_{k}" file="{_attr(f)}" inertia="shell"/>' for k, f in enumerate(files)
    )
    bodies = []
    for k, o in enumerate(objects):
        joint = f'<freejoint name="object_{k}_free"/>' if free else ""
        bodies.append(
            f'<body name="object_{k}" pos="{_exact(o.position)}" quat="{_exact(o.orientation)}">{joint}'
            + _geom(f"object_{k}_{o.name}", "mesh", 2, "object", mesh=f"mesh_{files.index(mesh_path(o))}")
            + "</body>"
        )
    return f"""<mujoco model="jaxzms_workcell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <visual><map znear="0.01"/></visual>
  <asset>
    <material name="bench" rgba="0.55 0.45 0.35 1"/>
    <material name="robot" rgba="0.7 0.75 0.8 1"/>
    <material name="camera" rgba="0.2 0.2 0.2 1"/>
    <material name="object" rgba="0.85 0.2 0.2 1"/>
    {assets}
  </asset>
  <worldbody>
    <light pos="0.5 0 3" dir="0 0 -1"/>
    {_geom("floor", "plane", 0, "bench", size=f"{FLOOR_HALF:g} {FLOOR_HALF:g} 0.1")}
    {_geom("bench", "box", 0, "bench", size=_fmt(BENCH_HALF), pos=_fmt(BENCH_CENTRE))}
    <body name="base_link" pos="{_fmt(BASE_IN_WORLD)}">
      <site name="base_link" size="0.01"/>
      {_geom("base_link_geom", "capsule", 1, "robot", size="0.06", fromto="0 0 0.005 0 0 0.06")}
      <body name="base" quat="0 0 0 1">
        {_arm_xml()}
      </body>
    </body>
    {"".join(bodies)}
  </worldbody>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class SettleStats:
    """How a dropped world came to rest, measured at the end of its settling.

    Attributes:
      max_penetration_m: deepest interpenetration of any two collision geoms (objects, bench).
      max_speed_m_s: fastest point of any object (bound |v| + |w| r over its mesh), m/s.
      objects_on_bench: objects whose centre of mass lies over the bench top, above it.
      time_s: simulated time until rest, s.
      attempts: drops tried (1 + resamples) before this one settled.
      backend: 'mujoco' (C) or 'mjx-jax' / 'mjx-warp'.
    """

    max_penetration_m: float
    max_speed_m_s: float
    objects_on_bench: int
    time_s: float
    attempts: int
    backend: str = "mujoco"

    def to_json(self) -> dict:
        """summary.json's "settle" entry."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Scene:
    """A workcell with objects: its MJCF and the objects' ground truth.

    Attributes:
      name: label (a clutter scene names its layout and seed).
      objects: the objects in their poses.
      settle: how a dropped (settled) layout came to rest; None for placed layouts.
    """

    name: str
    objects: tuple[PlacedObject, ...]
    settle: SettleStats | None = None

    @property
    def xml(self) -> str:
        return mjcf(list(self.objects))

    def save(self, path) -> Path:
        """Write the MJCF (mesh paths relative to its folder): `python -m mujoco.viewer --mjcf PATH`."""
        from jaxzms.io.atomic import atomic_open

        path = Path(path)
        with atomic_open(path, "w") as f:
            f.write(mjcf(list(self.objects), relative_to=path.parent))
        return path

    def model(self):
        """Compile to a C MuJoCo MjModel."""
        import mujoco

        return mujoco.MjModel.from_xml_string(self.xml)

    def object_surface(self, n_per_object: int = 20000, seed: int = 0) -> np.ndarray:
        """Points sampled on every object's true surface, in base_link (for accuracy checks)."""
        out = []
        for o in self.objects:
            pts = meshes.sample_surface(meshes.load_mesh(o.mesh_file), n_per_object, seed)
            out.append(o.world_vertices(pts) - BASE_IN_WORLD)
        return np.concatenate(out) if out else np.zeros((0, 3))


def object_dir() -> Path:
    """The folder of generated object meshes (scenes/objects), written on first use."""
    here = Path(__file__).resolve().parents[3] / "scenes" / "objects"
    if here.parent.is_dir():
        target = here
    else:  # installed without the repository: a cache folder
        target = Path(tempfile.gettempdir()) / "jaxzms_objects"
    for name, make in meshes.OBJECTS.items():
        path = target / f"{name}.obj"
        if not path.exists():
            meshes.write_obj(path, make())
    return target


def footprint_radius(path: Path) -> float:
    v, _ = meshes.load_mesh(path)
    return float(np.max(np.linalg.norm(v[:, :2], axis=1)))


def user_object(path, *, scale: float = 1.0, workdir: Path | None = None) -> Path:
    """Prepare a user mesh (OBJ, STL, PLY): scale, centre on the z axis, rest on z = 0, write OBJ."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such mesh file: {path}")
    if path.suffix.lower() not in (".obj", ".stl", ".ply"):
        raise ValueError(f"{path}: mesh must be .obj, .stl or .ply, got {path.suffix!r}")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as err:  # trimesh raises many kinds
        raise ValueError(f"{path}: cannot read mesh: {err}") from None
    v = np.asarray(mesh.vertices, float) * scale
    f = np.asarray(mesh.faces, int)
    if len(f) == 0:
        raise ValueError(f"{path}: mesh has no faces")
    extent = v.max(0) - v.min(0)
    if extent.max() > 1.0:
        raise ValueError(
            f"{path}: mesh is {extent.max():.3g} m across after scale {scale}: "
            "is it in millimetres? pass --object-scale 0.001"
        )
    v = v - [(v[:, 0].max() + v[:, 0].min()) / 2, (v[:, 1].max() + v[:, 1].min()) / 2, v[:, 2].min()]
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", path.stem)[:64] or "mesh"
    out = Path(workdir or mesh_workdir()) / f"{safe}-{secrets.token_hex(4)}.obj"
    return meshes.write_obj(out, (v, f))


_MESH_DIR: list[Path] = []  # this process's folder of prepared meshes, made on first use
_MESH_PREFIX = "jaxzms_mesh_"


def mesh_workdir() -> Path:
    """This process's folder (in the temporary directory) for prepared user meshes: removed
    when the process exits; folders that killed processes left are removed on first use."""
    if _MESH_DIR and _MESH_DIR[0].is_dir():
        return _MESH_DIR[0]
    _remove_stale_mesh_dirs()
    pid = os.getpid()
    folder = Path(tempfile.mkdtemp(prefix=f"{_MESH_PREFIX}{pid}_"))
    _MESH_DIR[:] = [folder]
    atexit.register(_remove_mesh_dir, folder, pid)
    return folder


def _remove_mesh_dir(folder: Path, pid: int) -> None:
    if os.getpid() == pid:  # not from a forked child, whose parent still uses it
        shutil.rmtree(folder, ignore_errors=True)


def _remove_stale_mesh_dirs() -> None:
    pattern = re.compile(rf"^{_MESH_PREFIX}(\d+)_")
    try:
        entries = list(Path(tempfile.gettempdir()).iterdir())
    except OSError:
        return
    for entry in entries:
        m = pattern.match(entry.name)
        try:
            mine = entry.stat().st_uid == os.getuid()
        except (OSError, AttributeError):
            continue
        if m and mine and not process_alive(int(m.group(1))):
            shutil.rmtree(entry, ignore_errors=True)


def single(name: str = "soda_can", *, mesh_file: Path | None = None, yaw: float = 0.0) -> Scene:
    """One object at the thesis's place, world (0.4, 0, 1)."""
    path = mesh_file if mesh_file is not None else object_dir() / f"{name}.obj"
    if mesh_file is None and name not in meshes.OBJECTS:
        raise ValueError(f"unknown object {name!r}; choose from {sorted(meshes.OBJECTS)} or give a mesh file")
    return Scene(name, (PlacedObject(name, path, SINGLE_OBJECT_XY, yaw, footprint_radius(path)),))


def clutter(n: int = 15, seed: int = 0, *, names: list[str] | None = None, max_tries: int = 10000) -> Scene:
    """n objects at random, non-overlapping poses in the thesis's region, reproducible from seed."""
    rng = np.random.default_rng(seed)
    names = names or [k for k in meshes.OBJECTS if k not in ("two_cubes",)]
    folder = object_dir()
    radii = {k: footprint_radius(folder / f"{k}.obj") for k in names}
    placed: list[PlacedObject] = []
    (x0, x1), (y0, y1) = CLUTTER_REGION
    for _ in range(max_tries):
        if len(placed) == n:
            break
        name = names[rng.integers(len(names))]
        r = radii[name]
        xy = (float(rng.uniform(x0 + r, x1 - r)), float(rng.uniform(y0 + r, y1 - r)))
        if all(math.dist(xy, p.xy) > r + p.footprint + 0.005 for p in placed):
            placed.append(
                PlacedObject(name, folder / f"{name}.obj", xy, float(rng.uniform(0, 2 * math.pi)), r)
            )
    if len(placed) < n:
        raise ValueError(f"could not place {n} objects without overlap in the region (placed {len(placed)})")
    return Scene(f"clutter{n}_seed{seed}", tuple(placed))


__all__ = [
    "BASE_IN_WORLD", "BENCH_CENTRE", "BENCH_HALF", "BENCH_TOP_Z", "BENCH_XY", "CAMERA_MOUNT_RPY",
    "CAMERA_MOUNT_XYZ", "CLUTTER_REGION", "FLOOR_HALF", "LINK_RADIUS", "OPTICAL_RPY", "PlacedObject",
    "SCENE_GROUPS", "SINGLE_OBJECT_XY", "Scene", "SettleStats", "UR5_A", "UR5_ALPHA", "UR5_D",
    "UR5_JOINTS", "UR5_LINKS", "clutter", "footprint_radius", "mesh_workdir", "mjcf", "object_dir",
    "single", "user_object"
]
