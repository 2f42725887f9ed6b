"""Grasp sets on disk and as geometry: the gripper's boxes at an opening, grasps.ply, reading a
grasps.json back."""

from __future__ import annotations

import numpy as np

from jaxzms.common.rotations import quat_xyzw_to_matrix
from jaxzms.grasping.protocol import GraspSet
from jaxzms.sim.gripper_specs import Gripper


def gripper_boxes(gripper: Gripper, width: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The gripper's boxes at a given opening, in the gripper frame: [(centre (3,), size (3,))]
    for finger 1, finger 2 and the palm (what the collision test keeps free of points)."""
    g = gripper
    z0, z1 = -g.finger_length, g.pad_height / 2
    fx = width / 2 + g.finger_thickness / 2
    finger = np.array([g.finger_thickness, g.pad_width, z1 - z0])
    palm = np.array(g.palm_size)
    return [(np.array([-fx, 0.0, (z0 + z1) / 2]), finger), (np.array([fx, 0.0, (z0 + z1) / 2]), finger),
            (np.array([0.0, 0.0, z0 - palm[2] / 2]), palm)]


_BOX_SIGNS = np.array(np.meshgrid(*[[-0.5, 0.5]] * 3, indexing="ij")).reshape(3, -1).T


def gripper_box_corners(gripper: Gripper, openings) -> list[np.ndarray]:
    """The 8 corners (8, 3) of every gripper box (`gripper_boxes`) at each of the `openings`, in
    the gripper frame."""
    return [c + _BOX_SIGNS * size for w in openings for c, size in gripper_boxes(gripper, w)]


def write_grasp_meshes(path, grasps: GraspSet, gripper: Gripper):
    """Write the top grasps' gripper boxes as one PLY triangle mesh (atomically), coloured from
    red (best) to blue."""
    import trimesh

    from jaxzms.io.atomic import atomic_open

    meshes = []
    k = len(grasps.score)
    for i in range(k):
        t = np.eye(4)
        t[:3, :3] = grasps.rotation[i]
        t[:3, 3] = grasps.position[i]
        colour = np.array([255 * (1 - i / max(k - 1, 1)), 40, 255 * i / max(k - 1, 1), 255], np.uint8)
        for centre, size in gripper_boxes(gripper, float(grasps.width[i])):
            local = np.eye(4)
            local[:3, 3] = centre
            box = trimesh.creation.box(extents=size, transform=t @ local)
            box.visual.face_colors = colour
            meshes.append(box)
    mesh = trimesh.util.concatenate(meshes) if meshes else trimesh.Trimesh()
    with atomic_open(path, "wb") as f:
        f.write(mesh.export(file_type="ply"))
    return path


def load_grasps(path) -> tuple[GraspSet, Gripper]:
    """Read a `jaxzms grasp` grasps.json back: (GraspSet without its cloud, the gripper).

    Raises ValueError naming the file (and for bad JSON its line and column, for a bad entry
    the grasp and the field) where it is not such a file."""
    from jaxzms.io.captures import read_json

    doc = read_json(path, "grasps")
    try:
        g = doc["gripper"]
        gripper = Gripper(**{**g, "palm_size": tuple(g["palm_size"])})
        rows = doc["grasps"]
        rot = np.array([quat_xyzw_to_matrix(r["quaternion_xyzw"]) for r in rows]).reshape(-1, 3, 3)
        gs = GraspSet(
            position=np.array([r["position"] for r in rows], float).reshape(-1, 3), rotation=rot,
            width=np.array([r["width"] for r in rows], float),
            score=np.array([r["score"] for r in rows], float),
            contact=np.array([r["contact_scores"] for r in rows], float).reshape(-1, 2),
            contacts=np.array([r["contact_points"] for r in rows], int).reshape(-1, 2),
            tip_shift=np.array([r.get("tip_shift", 0.0) for r in rows], float),
            candidates=int(doc["candidates"]), feasible=int(doc["feasible"]), rejected=doc["rejected"],
            cloud=np.zeros((0, 3), np.float32), timings=doc.get("timings_s", {}),
            type=np.array([r.get("type", "antipodal") for r in rows], dtype=object),
            ranker=doc.get("ranker", "locomo"))
    except KeyError as err:
        raise ValueError(f"{path}: not a jaxzms grasps.json: no {err.args[0]!r} field") from None
    except (TypeError, ValueError, AttributeError) as err:
        raise ValueError(f"{path}: not a jaxzms grasps.json: a field has the wrong type or shape ({err})") \
            from None
    if not (np.all(np.isfinite(gs.position)) and np.all(np.isfinite(gs.rotation))):
        raise ValueError(f"{path}: grasp positions and quaternions must be finite")
    return gs, gripper


__all__ = [
    "gripper_box_corners", "gripper_boxes", "load_grasps", "write_grasp_meshes"
]
