"""The pool: one MuJoCo model for a batch of worlds, so one batched render serves them all.

Free copies of each mesh, as many as the busiest world needs; `world_qpos` parks a world's
unused copies inside the bench box (`scene.BENCH_CENTRE`), out of every ray's reach, and
`render_pool` renders every world x view in one MJX Warp call or by C MuJoCo rays, each
world's depth equal to its own model's.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import mujoco
import numpy as np

from jaxzms.kernels.camera import Intrinsics
from jaxzms.sim import render
from jaxzms.sim import scene as scn
from jaxzms.sim.meshes import mesh_vertices

BENCH_CENTRE, BENCH_HALF = scn.BENCH_CENTRE, scn.BENCH_HALF


@dataclasses.dataclass(frozen=True)
class Pool:
    """One MjModel for a batch of worlds: the workcell and free-jointed copies of every mesh.

    Attributes:
      model: the workcell's MjModel (`scene.mjcf`, no contacts) with one free body per slot;
        qpos = the arm's six joints, then each slot's (position, quaternion w x y z).
      slots: (S,) mesh file of each slot (the copies of one file are consecutive).
      names: (S,) object name of each slot.
      qpos_adr: (S,) qpos address of each slot's free joint.
      park: (S, 7) each slot's parked pose: inside the bench box, out of every ray's reach.
    """

    model: object
    slots: tuple
    names: tuple
    qpos_adr: np.ndarray
    park: np.ndarray

    @property
    def nq(self) -> int:
        return int(self.model.nq)


def slot_files(scenes) -> list[tuple[Path, str]]:
    """(mesh file, name) of each slot a batch needs: every mesh file as many times as the
    world with the most objects of that file has them, in first-seen order."""
    need: dict[Path, int] = {}
    label: dict[Path, str] = {}
    for sc in scenes:
        count: dict[Path, int] = {}
        for o in sc.objects:
            key = Path(o.mesh_file).resolve()
            count[key] = count.get(key, 0) + 1
            label.setdefault(key, o.name)
        for key, c in count.items():
            need[key] = max(need.get(key, 0), c)
    return [(key, label[key]) for key, c in need.items() for _ in range(c)]


def park_pose(mesh_file: Path) -> np.ndarray:
    """(7,) a pose that puts the mesh's bounding box at the bench box's centre (identity turn).

    Raises:
      ValueError: the mesh does not fit strictly inside the bench box.
    """
    v = mesh_vertices(Path(mesh_file))
    lo, hi = v.min(0), v.max(0)
    if np.any((hi - lo) / 2 >= BENCH_HALF - 1e-3):
        raise ValueError(f"{mesh_file}: {np.round(hi - lo, 3)} m across does not fit inside the bench box "
                         "(where a pool parks the copies a world does not use)")
    return np.concatenate([BENCH_CENTRE - (lo + hi) / 2, [1.0, 0.0, 0.0, 0.0]])


def pool_model(scenes) -> Pool:
    """The pool of a batch of scenes: the workcell with enough free copies of each mesh file
    for every scene's objects (`slot_files`), all parked (qpos0)."""
    slots = slot_files(scenes)
    park = np.array([park_pose(f) for f, _ in slots]).reshape(-1, 7)
    placed = [scn.PlacedObject(name, f, (float(p[0]), float(p[1])), z=float(p[2] - scn.BENCH_TOP_Z),
                               quat=tuple(float(x) for x in p[3:]))
              for (f, name), p in zip(slots, park)]
    model = mujoco.MjModel.from_xml_string(scn.mjcf(placed, free=True))
    adr = np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"object_{k}_free")]
                    for k in range(len(slots))], int)
    return Pool(model, tuple(f for f, _ in slots), tuple(n for _, n in slots), adr, park)


def world_slots(pool: Pool, scene: scn.Scene) -> np.ndarray:
    """(n,) the slot of each of the scene's objects: the k-th object of a mesh file takes that
    file's k-th copy.

    Raises:
      ValueError: the pool has too few copies of a file (it was built for other scenes).
    """
    used: dict[Path, int] = {}
    out = []
    for o in scene.objects:
        key = Path(o.mesh_file).resolve()
        k = used.get(key, 0)
        used[key] = k + 1
        copies = [i for i, f in enumerate(pool.slots) if f == key]
        if k >= len(copies):
            raise ValueError(f"scene {scene.name!r}: the pool has {len(copies)} copies of {key.name}, "
                             f"the scene needs {k + 1}")
        out.append(copies[k])
    return np.array(out, int)


def world_qpos(pool: Pool, scene: scn.Scene, arm=None) -> np.ndarray:
    """qpos of the pool model for one world: its objects in their poses, every other slot
    parked; (nq,) with the arm at zero, or (V, nq) for (V, 6) arm joint angles."""
    q = np.array(pool.model.qpos0, float)
    for k, a in enumerate(pool.qpos_adr):
        q[a: a + 7] = pool.park[k]
    for o, s in zip(scene.objects, world_slots(pool, scene)):
        a = pool.qpos_adr[s]
        q[a: a + 3] = o.position
        q[a + 3: a + 7] = o.orientation
    if arm is None:
        return q
    arm = np.asarray(arm, float).reshape(-1, 6)
    out = np.repeat(q[None], len(arm), 0)
    out[:, :6] = arm
    return out


def pool_rows(pool: Pool, scenes, arm) -> np.ndarray:
    """(W * V, nq) qpos rows of every world x view, world-major; arm: (V, 6) or (W, V, 6)."""
    arm = np.asarray(arm, float)
    arm = np.broadcast_to(arm, (len(scenes), *arm.shape[-2:])) if arm.ndim == 2 else arm
    return np.concatenate([world_qpos(pool, sc, a) for sc, a in zip(scenes, arm)])


def render_pool(pool: Pool, scenes, arm, intrinsics: Intrinsics, *, renderer: str = "mujoco",
                threads: int | None = None) -> np.ndarray:
    """(W, V, H, W) z-depth of every world x view of the pool model, metres.

    renderer 'warp': all W x V rows in one MJX Warp batch-renderer call (GPU; CPU too);
    'mujoco': C MuJoCo rays (`render.depth_mujoco`), views side by side on `threads`.

    Args:
      arm: (V, 6) joint angles of the views, or (W, V, 6) per world.
    """
    rows = pool_rows(pool, scenes, arm)
    nview = len(rows) // max(1, len(scenes))
    if renderer == "warp":
        depth = render.depth_warp(pool.model, rows, intrinsics)
    elif renderer == "mujoco":
        one = functools.partial(render.depth_mujoco, pool.model, intrinsics=intrinsics)
        with ThreadPoolExecutor(max(1, threads or os.cpu_count() or 1)) as ex:
            views = list(ex.map(lambda q: one(q[None]), rows))
        empty = np.zeros((0, intrinsics.height, intrinsics.width), np.float32)
        depth = np.concatenate(views) if views else empty
    else:
        raise ValueError(f"renderer must be 'mujoco' or 'warp', got {renderer!r}")
    return depth.reshape(len(scenes), nview, intrinsics.height, intrinsics.width)


__all__ = [
    "Pool", "park_pose", "pool_model", "pool_rows", "render_pool", "slot_files", "world_qpos",
    "world_slots"
]
