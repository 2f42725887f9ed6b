"""Trial replay's data: a `jaxzms trial` folder read back (`load_replay`) and the trial world's
geoms as triangle meshes posed at a sample (`geom_meshes`), for the viewer's `ReplayApp`.

`jaxzms view OUT` on a `jaxzms trial` folder: the trial world's geoms as meshes, moved through
the samples of trajectories.npz (gripper body and objects; the fingers, whose travel is not
recorded, open at the stroke until the close phase, then closing at the servo's speed down to
the trial's measured opening, trials.csv's opening_m).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from jaxzms.common.rotations import matrix_to_quat
from jaxzms.sim import meshes
from jaxzms.sim import scene as scn

TRIAL_FILES = ("trajectories.npz", "trials.csv", "summary.json")
"""A folder holding these is a `jaxzms trial` output, replayed instead of shown as a cloud."""
SUCCESS_RGB = (40, 180, 60)
FAILURE_RGB = (220, 40, 40)


@dataclasses.dataclass
class GeomMesh:
    """One geom of an MjModel as a triangle mesh for viser.

    Attributes:
      name: the geom's name (geom_<id> where unnamed).
      vertices: (V, 3) in the geom's frame; faces: (F, 3) int.
      colour: (r, g, b) 0-255; opacity: 0-1.
      position: (3,) world; wxyz: (4,) world quaternion (w, x, y, z).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    colour: tuple
    opacity: float
    position: np.ndarray
    wxyz: np.ndarray
    geom: int = -1


def geom_shape(model, g: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices, faces) of geom `g` in its own frame: mesh geoms from model.mesh_vert /
    mesh_face, boxes, spheres, capsules and cylinders from trimesh primitives; None for the rest
    (planes, height fields)."""
    import mujoco
    import trimesh

    t, size = int(model.geom_type[g]), np.asarray(model.geom_size[g], float)
    gt = mujoco.mjtGeom
    if t == gt.mjGEOM_MESH:
        m = int(model.geom_dataid[g])
        va, vn = model.mesh_vertadr[m], model.mesh_vertnum[m]
        fa, fn = model.mesh_faceadr[m], model.mesh_facenum[m]
        return np.asarray(model.mesh_vert[va: va + vn], float), np.asarray(model.mesh_face[fa: fa + fn], int)
    if t == gt.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif t == gt.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif t == gt.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 16])
    elif t == gt.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=32)
    else:
        return None
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int)


def geom_poses(model, qpos) -> tuple[np.ndarray, np.ndarray]:
    """World (positions (G, 3), quaternions w x y z (G, 4)) of every geom at `qpos` (forward
    kinematics only)."""
    import mujoco

    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(qpos, float)
    mujoco.mj_kinematics(model, data)
    quat = np.zeros((model.ngeom, 4))
    for g in range(model.ngeom):
        quat[g] = matrix_to_quat(data.geom_xmat[g].reshape(3, 3))
    return data.geom_xpos.copy(), quat


def geom_meshes(model, qpos) -> list[GeomMesh]:
    """Every drawable geom of `model` at `qpos`: its mesh in its frame and its world pose."""
    import mujoco

    pos, quat = geom_poses(model, qpos)
    out = []
    for g in range(model.ngeom):
        shape = geom_shape(model, g)
        if shape is None:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom_{g}"
        rgba = np.asarray(model.geom_rgba[g], float)
        out.append(GeomMesh(name, shape[0], shape[1], tuple(int(round(255 * c)) for c in rgba[:3]),
                            float(rgba[3]), pos[g], quat[g], g))
    return out


def replay_model(gripper, physics, objects) -> object:
    """The MjModel drawn in a replay: the bench, each (name, mesh file) object as one free body
    whose frame is the mesh file's (the whole mesh, not the trial's convex parts), the gripper."""
    import mujoco

    from jaxzms.sim import gripper_physics as gm

    spec = gm.gripper_spec(gripper, physics)
    spec.worldbody.add_geom(name="bench", type=mujoco.mjtGeom.mjGEOM_BOX, size=scn.BENCH_HALF.tolist(),
                            pos=scn.BENCH_CENTRE.tolist(), rgba=[0.55, 0.45, 0.35, 0.5])
    for k, (_, mesh_file) in enumerate(objects):
        v, f = meshes.load_mesh(mesh_file)
        mesh = spec.add_mesh(name=f"object_{k}")
        mesh.uservert = np.asarray(v, np.float64).ravel().tolist()
        mesh.userface = np.asarray(f, np.int32).ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # open meshes compile too
        body = spec.worldbody.add_body(name=f"object_{k}")
        body.add_freejoint(name=f"object_{k}_free")
        body.explicitinertial = True
        body.mass, body.inertia = 1.0, [1e-3, 1e-3, 1e-3]
        body.add_geom(name=f"object_{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"object_{k}",
                      mass=0.0, rgba=[0.85, 0.45, 0.2, 1])
    return spec.compile()


@dataclasses.dataclass
class Replay:
    """A `jaxzms trial` folder, ready to replay.

    Attributes:
      name: the folder's name.
      rows: trials.csv's rows (rank, trial, success, failure, opening_m, ...), one per trial.
      time: (S,) s; gripper_pose: (T, S, 7) and object_pose: (T, S, n, 7), world, pos + wxyz.
      phases: phase -> [first, end) in samples of trajectories.npz.
      gripper: its `jaxzms.sim.gripper_specs.Gripper`; close_speed: the fingers' closing rate, m/s.
      model: the MjModel drawn (`replay_model`); gripper_qpos, finger_qpos, object_qpos: its
        qpos addresses.
    """

    name: str
    rows: list
    time: np.ndarray
    gripper_pose: np.ndarray
    object_pose: np.ndarray
    phases: dict
    gripper: object
    close_speed: float
    model: object
    gripper_qpos: int
    finger_qpos: np.ndarray
    object_qpos: np.ndarray

    def opening(self, t: int, s: int) -> float:
        """The drawn pad opening of trial t at sample s: the stroke until the close phase, then
        closing at close_speed down to the trial's measured opening."""
        stroke = float(self.gripper.stroke)
        start = self.phases.get("close", [len(self.time)])[0]
        if s < start:
            return stroke
        final = float(self.rows[t]["opening_m"])
        final = stroke if not np.isfinite(final) else min(max(final, 0.0), stroke)
        return max(final, stroke - self.close_speed * float(self.time[s] - self.time[min(start, s)]))

    def qpos(self, t: int, s: int) -> np.ndarray:
        """The model's qpos at trial t, sample s."""
        q = np.zeros(self.model.nq)
        q[self.gripper_qpos: self.gripper_qpos + 7] = self.gripper_pose[t, s]
        q[self.finger_qpos] = (float(self.gripper.stroke) - self.opening(t, s)) / 2
        for k, a in enumerate(self.object_qpos):
            q[a: a + 7] = self.object_pose[t, s, k]
        return q

    def label(self, t: int) -> str:
        r = self.rows[t]
        outcome = "success" if int(r["success"]) else f"failure: {r['failure']}"
        kind = f"{r['type']} " if r.get("type") else ""
        touch = ""
        if r.get("first_contact"):  # what touched first, when, and where that was on the sensed data
            where = f", {r['first_contact_in']}" if r.get("first_contact_in") else ""
            touch = f"; first {r['first_contact']} at {float(r['first_contact_s']):.2f} s{where}"
        return f"{kind}rank {r['rank']} / trial {r['trial']} ({outcome}{touch})"


def is_trial_folder(path) -> bool:
    """Whether `path` is a `jaxzms trial` output folder (TRIAL_FILES)."""
    path = Path(path)
    return path.is_dir() and all((path / f).is_file() for f in TRIAL_FILES)


def trial_gripper(parameters: dict):
    """(Gripper, GripperPhysics) of a trial summary's parameters: a preset matched by name, else
    the stored geometry; physics defaults where absent."""
    from jaxzms.sim.gripper_physics import GripperPhysics
    from jaxzms.sim.gripper_specs import PRESETS, Gripper

    def kwargs(cls, d):
        names = {f.name for f in dataclasses.fields(cls)}
        return {k: tuple(v) if isinstance(v, list) else v for k, v in (d or {}).items() if k in names}

    g = parameters.get("gripper") or {}
    gripper = next((p for p in PRESETS.values() if p.name == g.get("name")), None)
    if gripper is None:
        gripper = Gripper(**kwargs(Gripper, g)) if g else PRESETS["2f85"]
    return gripper, GripperPhysics(**kwargs(GripperPhysics, parameters.get("physics")))


def _object_meshes(meta: dict) -> list[tuple[str, Path]]:

    out = []
    for o in meta.get("objects", []):
        path = Path(o["mesh_file"])
        if not path.is_file():
            path = scn.object_dir() / f"{o['name']}.obj"  # a library object, moved since
        if not path.is_file():
            raise ValueError(f"object {o['name']!r}: its mesh {o['mesh_file']} is missing")
        out.append((o["name"], path))
    return out


def load_replay(folder) -> Replay:
    """A complete `jaxzms trial` folder (`io.folders.check_complete`) as a `Replay`."""
    import csv
    import json

    import mujoco

    from jaxzms.io.folders import check_complete

    folder = check_complete(folder)
    summary = json.loads((folder / "summary.json").read_text())
    with open(folder / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    with np.load(folder / "trajectories.npz") as z:
        arrays = {k: z[k] for k in ("time", "gripper_pose", "object_pose")}
        meta = json.loads(str(z["meta"]))
    if len(rows) != len(arrays["gripper_pose"]):
        raise ValueError(f"{folder}: trials.csv has {len(rows)} rows, trajectories.npz "
                         f"{len(arrays['gripper_pose'])} trials")
    params = summary.get("parameters", {})
    gripper, physics = trial_gripper(params)
    objects = _object_meshes(meta)
    model = replay_model(gripper, physics, objects)
    adr = lambda name: int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)])  # noqa: E731
    from jaxzms.sim.gripper_physics import NAMES

    return Replay(
        name=folder.name, rows=rows, time=arrays["time"], gripper_pose=arrays["gripper_pose"],
        object_pose=arrays["object_pose"][:, :, : len(objects)], phases=meta.get("phases", {}),
        gripper=gripper, close_speed=float(physics.close_speed), model=model,
        gripper_qpos=adr("gripper_free"), finger_qpos=np.array([adr(j) for j in NAMES.joints], int),
        object_qpos=np.array([adr(f"object_{k}_free") for k in range(len(objects))], int))


__all__ = [
    "FAILURE_RGB", "GeomMesh", "Replay", "SUCCESS_RGB", "TRIAL_FILES", "geom_meshes", "geom_poses",
    "geom_shape", "is_trial_folder", "load_replay", "replay_model", "trial_gripper"
]
