"""The trial world: the grasp-trial protocol's parameters (`TrialConfig`) and the compiled MuJoCo
model of a scene with the physical gripper (`TrialModel`, `build`), which settling shares.

The bench box, the scene's objects as free bodies and the gripper, with `config`'s options;
`TrialModel` indexes what the runners and the classifier read.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from jaxzms.sim import gripper_physics as gm
from jaxzms.sim import meshes
from jaxzms.sim import physics_objects as po
from jaxzms.sim import scene as scn
from jaxzms.sim.gripper_specs import ROBOTIQ_2F85, Gripper


@dataclasses.dataclass(frozen=True)
class TrialConfig:
    """The grasp-trial protocol and its physics (SI units: m, s, rad unless named _deg).

    Attributes:
      gripper: the gripper geometry (a `jaxzms.sim.gripper_specs` preset).
      physics: gripper masses, force, servo and pad contact.
      objects: object density, friction and convex decomposition.
      timestep: physics step, s.
      integrator: 'implicitfast' (stable with the stiff servos and welds) or 'euler'.
      cone: friction cone, 'elliptic' or 'pyramidal'. Elliptic (the true Coulomb cone): MJX's
        float32 pyramidal cone went NaN while squeezing with pad friction <= 0.01, and both
        cones hold the seed objects in C MuJoCo. (A colleague saw a 0.05 kg finger sink through
        a cylinder with elliptic cones at impratio 10; 0.15 kg fingers, pad solref 0.004 and
        impratio 1 hold: tests/sim/test_execution.py checks the pad force and the opening.)
      impratio: ratio of frictional to normal constraint impedance (1: MuJoCo's default; higher
        values made light fingers sink into objects).
      solver_iterations, ls_iterations: constraint solver (Newton) iteration caps.
      settle_time: objects settle while the open gripper waits at the pre-grasp pose, s.
      pregrasp_distance: pre-grasp pose, this far back along the approach (-z of the grasp).
      approach_speed: mean speed of the approach, m/s.
      squeeze_time: after the fingers are commanded shut, time to settle the squeeze, s.
      lift_height: straight up (world z), m; lift_speed: its mean speed, m/s.
      lift_hold: pause after the lift, s.
      shake_amplitude: +- along world x, then y, m; shake_speed: peak speed of each stroke, m/s.
      final_hold: pause at the end, s.
      sample_dt: states are sampled (contacts judged, trajectories recorded) every this many s.
      push_tolerance: the target moving more than this during the approach is a push (recorded;
        a failed trial that was pushed is a collision), m.
      hold_tolerance: a pad within this distance of the target touches it, m.
      empty_opening: fingers closed to less than this opening hold nothing (the pads passed the
        object, whatever they graze), m.
      min_lift: success needs the target at least this far above its resting height, m.
      position_noise: +- per axis on the grasp position for trials 1.., m.
      rotation_noise_deg: largest rotation of the grasp for trials 1.., degrees.
    """

    gripper: Gripper = ROBOTIQ_2F85
    physics: gm.GripperPhysics = gm.GripperPhysics()
    objects: po.ObjectPhysics = po.ObjectPhysics()
    timestep: float = 0.002
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    impratio: float = 1.0
    solver_iterations: int = 50
    ls_iterations: int = 20
    settle_time: float = 0.2
    pregrasp_distance: float = 0.10
    approach_speed: float = 0.2
    squeeze_time: float = 0.25
    lift_height: float = 0.20
    lift_speed: float = 0.2
    lift_hold: float = 0.2
    shake_amplitude: float = 0.05
    shake_speed: float = 0.5
    final_hold: float = 0.3
    sample_dt: float = 0.02
    push_tolerance: float = 0.01
    hold_tolerance: float = 0.001
    empty_opening: float = 0.001
    min_lift: float = 0.10
    position_noise: float = 0.002
    rotation_noise_deg: float = 2.0

    def __post_init__(self):
        for f in ("timestep", "pregrasp_distance", "approach_speed", "lift_speed", "shake_speed",
                  "sample_dt", "push_tolerance", "hold_tolerance", "empty_opening"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"TrialConfig.{f} must be finite and > 0, got {v!r}")
        for f in ("settle_time", "squeeze_time", "lift_height", "lift_hold", "shake_amplitude",
                  "final_hold", "min_lift", "position_noise", "rotation_noise_deg"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"TrialConfig.{f} must be finite and >= 0, got {v!r}")
        if self.integrator not in ("implicitfast", "euler"):
            raise ValueError(f"integrator must be 'implicitfast' or 'euler', got {self.integrator!r}")
        if self.cone not in ("pyramidal", "elliptic"):
            raise ValueError(f"cone must be 'pyramidal' or 'elliptic', got {self.cone!r}")
        if self.sample_dt < self.timestep:
            raise ValueError("sample_dt must be at least one timestep")
        if self.min_lift > self.lift_height:
            raise ValueError("min_lift cannot exceed lift_height")

    @property
    def steps_per_sample(self) -> int:
        return max(1, round(self.sample_dt / self.timestep))


# --------------------------------------------------------------------------------------------
# The model


@dataclasses.dataclass(frozen=True)
class TrialModel:
    """A compiled trial world and the indices the runners and the classifier need.

    Attributes:
      model: the MjModel simulated (no collision margins: MJX meshes allow none).
      probe: the same model with the gripper's geom margin = hold_tolerance, used only to list
        the contacts of sampled states (distances within the tolerance are reported).
      scene: the scene it was built from.
      gripper_qpos: qpos address of the gripper's free joint (7 values: pos, quat w x y z).
      finger_qpos: (2,) qpos addresses of the finger slides.
      object_qpos: (n_objects,) qpos addresses of the objects' free joints.
      object_body: (n_objects,) body ids.
      geom_part: (ngeom,) int: 0 other, 1 palm, 2 finger 1, 3 finger 2, 4 bench, 5 + k object k.
      object_mass: (n_objects,) kg.
      object_vertices: list of (V, 3) points on each object's surface in its body frame: the
        mesh vertices and `SURFACE_SAMPLES` points spread over its faces (a box's 8 corners
        alone put a grasp on its face nearer another object's dense vertices).
    """

    model: mujoco.MjModel
    probe: mujoco.MjModel
    scene: scn.Scene
    gripper_qpos: int
    finger_qpos: np.ndarray
    object_qpos: np.ndarray
    object_body: np.ndarray
    geom_part: np.ndarray
    object_mass: np.ndarray
    object_vertices: list

    @property
    def n_objects(self) -> int:
        return len(self.object_body)


PART_PALM, PART_FINGER1, PART_FINGER2, PART_BENCH, PART_OBJECT = 1, 2, 3, 4, 5

_CONE = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
_INTEGRATOR = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               "euler": mujoco.mjtIntegrator.mjINT_EULER}


def objects_spec(scene: scn.Scene, config: TrialConfig) -> tuple[mujoco.MjSpec, list]:
    """The MjSpec of the trials' physics without a gripper: `config`'s options, the bench box
    and the scene's objects as free bodies `object_K` at their poses (settling uses it too, so a
    settled world rests in the trials' physics).

    Returns:
      (spec, mass properties of each object).
    """
    spec = mujoco.MjSpec()
    spec.modelname = f"trial_{scene.name}"
    o = spec.option
    o.timestep = config.timestep
    o.integrator = _INTEGRATOR[config.integrator]
    o.cone = _CONE[config.cone]
    o.impratio = config.impratio
    o.iterations = config.solver_iterations
    o.ls_iterations = config.ls_iterations
    spec.worldbody.add_geom(name="bench", type=mujoco.mjtGeom.mjGEOM_BOX, size=scn.BENCH_HALF.tolist(),
                            pos=scn.BENCH_CENTRE.tolist(), contype=gm.WORLD_CONTYPE,
                            conaffinity=gm.WORLD_CONAFFINITY,
                            friction=[config.objects.bench_friction, 0.005, 0.0001],
                            solimp=list(config.objects.solimp), group=0,
                            rgba=[0.55, 0.45, 0.35, 1])
    spec.worldbody.add_light(pos=[0.5, 0, 3], dir=[0, 0, -1])
    props = []
    for k, obj in enumerate(scene.objects):
        props.append(po.add_object(spec, f"object_{k}", obj.mesh_file, obj.position, obj.orientation,
                                   density=config.objects.density_of(obj.name), physics=config.objects))
    return spec, props


def trial_spec(scene: scn.Scene, config: TrialConfig, *, margin: float = 0.0) -> tuple[mujoco.MjSpec, list]:
    """The MjSpec of a trial world: bench box, the scene's objects as free bodies, the gripper.

    Returns:
      (spec, mass properties of each object).
    """
    spec, props = objects_spec(scene, config)
    gm.add_gripper(spec, config.gripper, config.physics)
    if margin > 0:
        for g in spec.geoms:
            if g.contype == gm.GRIPPER_CONTYPE:
                g.margin = margin
    return spec, props


SURFACE_SAMPLES = 4096
"""Points sampled on each object's faces for `nearest_object` (spacing ~2 mm on a can)."""


def surface_points(mesh_file) -> np.ndarray:
    """(V + SURFACE_SAMPLES, 3) the mesh's vertices and points spread over its faces (seeded)."""
    v, f = meshes.load_mesh(mesh_file)
    return np.concatenate([v, meshes.sample_surface((v, f), SURFACE_SAMPLES, 0)])


def build(scene: scn.Scene, config: TrialConfig) -> TrialModel:
    """Compile the trial world of `scene` (see `trial_spec`) and index it."""
    spec, props = trial_spec(scene, config)
    model = spec.compile()
    probe = trial_spec(scene, config, margin=config.hold_tolerance)[0].compile()
    n = gm.NAMES
    jid = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)  # noqa: E731
    bid = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
    part = np.zeros(model.ngeom, int)
    gid = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)  # noqa: E731
    part[gid("bench")] = PART_BENCH
    part[gid(n.palm_geom)] = PART_PALM
    for k in range(2):
        part[gid(n.pad_geoms[k])] = PART_FINGER1 + k
        part[gid(n.shank_geoms[k])] = PART_FINGER1 + k
    obj_body = np.array([bid(f"object_{k}") for k in range(len(scene.objects))], int)
    for k, b in enumerate(obj_body):
        part[model.geom_bodyid == b] = PART_OBJECT + k
    verts = [surface_points(o.mesh_file) for o in scene.objects]
    return TrialModel(
        model=model, probe=probe, scene=scene,
        gripper_qpos=int(model.jnt_qposadr[jid("gripper_free")]),
        finger_qpos=np.array([model.jnt_qposadr[jid(j)] for j in n.joints], int),
        object_qpos=np.array([model.jnt_qposadr[jid(f"object_{k}_free")]
                              for k in range(len(scene.objects))], int),
        object_body=obj_body, geom_part=part,
        object_mass=np.array([p.mass for p in props]), object_vertices=verts)


__all__ = [
    "SURFACE_SAMPLES", "TrialConfig", "TrialModel", "build", "objects_spec", "surface_points",
    "trial_spec"
]
