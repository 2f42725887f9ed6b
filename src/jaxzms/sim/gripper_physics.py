"""The physical parallel-jaw gripper of the grasp trials, built with `mujoco.MjSpec`.

One `Gripper` preset (jaxzms.sim.gripper_specs) gives the geometry; `GripperPhysics` the masses, the grip
force, the servo and the pad contact. The model, in the gripper frame of jaxzms.sim.gripper_specs (origin
midway between the pad centres, x the closing axis, z the approach, palm at negative z):

    gripper_target (mocap body)  --weld-->  gripper (free body: palm box)
                                              |- finger_1 (slide along +x): pad, shank
                                              |- finger_2 (slide along -x): pad, shank

A finger's joint coordinate q is its closing travel: q = 0 is open at the stroke, q = stroke/2
is shut, so the pad-to-pad opening is stroke - q1 - q2. The two fingers are coupled (equality
q1 = q2, as the 2F-85's single motor and linkage move both) and each has a position servo on the
shared command with its force clipped at `grip_force`: a finger closes at the commanded speed
until it meets the object, then squeezes with at most `grip_force` (the 2F-85 datasheet range is
20-235 N). The pad is the finger's inner face over pad_width x pad_height about the pad centre;
the shank, from the pad back to the palm, is set back `shank_recess` from the pad face so only
the pads meet an object in a parallel grasp.

The base is driven kinematically: the mocap body follows the scripted trajectory and a stiff
weld pulls the free gripper body onto it (gravity compensated, as the arm carries it), so contact
forces act on a body of realistic mass instead of an infinitely stiff one.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from jaxzms.sim.gripper_specs import Gripper

MIN_PAD_FRICTION = 1e-3
"""Smallest pad friction simulated. MuJoCo's friction cones degenerate as mu -> 0: at
mu = 1e-4 a squeezed box or can sank through the pads (pyramidal cone, C MuJoCo 3.17), at 1e-3
they slip out as they should (a 60 N grip then holds 0.12 N, far below any seed object's weight).
Kept at condim 4 (not a frictionless condim 1), so pad friction stays a number that batched
MJX worlds can vary."""


def pad_friction(mu: float) -> float:
    """The pad friction simulated for a requested coefficient (>= MIN_PAD_FRICTION)."""
    return max(float(mu), MIN_PAD_FRICTION)


GRIPPER_CONTYPE = 2
"""Collision bits: gripper geoms (contype 2, conaffinity 0) collide with the bench and objects
(contype 1, conaffinity 3), never with each other."""
WORLD_CONTYPE = 1
WORLD_CONAFFINITY = 3


@dataclasses.dataclass(frozen=True)
class GripperPhysics:
    """Masses, actuation and contact of the simulated gripper (SI units).

    Attributes:
      grip_force: force limit of each finger's servo, N. 60 N: within the 2F-85's 20-235 N,
        a firm but not crushing grip; with pad_friction 1 it holds 2 * 1 * 60 = 120 N of load,
        an order of magnitude above the seed objects' weight plus the shake's inertia.
      pad_friction: Coulomb coefficient of the pads (the pad geom has priority, so it alone sets
        pad contacts). 1.0: silicone / rubber fingertip pads on dry objects measure 0.8-1.2.
        Values below `MIN_PAD_FRICTION` are raised to it.
      torsional_friction: pad torsional coefficient (MuJoCo's spin friction, a length, m): a soft
        pad resists turning about the contact normal over its contact patch; 0 pivots freely.
      finger_friction: friction of the shanks and the palm.
      palm_mass: kg; 2F-85 total 0.925 kg.
      finger_mass: kg per finger (pad, fingertip and linkage share).
      servo_kp: finger servo stiffness, N/m: a few mm of position error saturate grip_force.
      servo_damping_ratio: finger servo damping, as a ratio of critical for finger_mass.
      close_speed: opening rate while closing, m/s (2F-85: 0.02-0.15 m/s).
      pad_solref: (timeconst s, dampratio) of pad contacts. 0.004 s = 2 timesteps of 2 ms,
        the stiffest MuJoCo allows at that step: a 60 N squeeze sinks < 1 mm into the object.
      pad_solimp: impedance of pad contacts (d0, dwidth, width m, midpoint, power).
      weld_solref: (timeconst, dampratio) of the weld from the mocap target to the palm.
      shank_recess: how far the shank's inner face stands back from the pad face, m.
    """

    grip_force: float = 60.0
    pad_friction: float = 1.0
    torsional_friction: float = 0.003
    finger_friction: float = 0.5
    palm_mass: float = 0.625
    finger_mass: float = 0.15
    servo_kp: float = 20000.0
    servo_damping_ratio: float = 1.0
    close_speed: float = 0.15
    pad_solref: tuple[float, float] = (0.004, 1.0)
    pad_solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    weld_solref: tuple[float, float] = (0.01, 1.0)
    shank_recess: float = 0.002

    def __post_init__(self):
        for f in ("grip_force", "palm_mass", "finger_mass", "servo_kp", "close_speed"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"GripperPhysics.{f} must be finite and > 0, got {v!r}")
        for f in ("pad_friction", "torsional_friction", "finger_friction", "servo_damping_ratio",
                  "shank_recess"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"GripperPhysics.{f} must be finite and >= 0, got {v!r}")

    @property
    def servo_kv(self) -> float:
        """Servo damping, N s/m."""
        return 2 * self.servo_damping_ratio * math.sqrt(self.servo_kp * self.finger_mass)


@dataclasses.dataclass(frozen=True)
class GripperNames:
    """Names of the gripper's elements in a compiled model."""

    target: str = "gripper_target"
    body: str = "gripper"
    fingers: tuple[str, str] = ("finger_1", "finger_2")
    joints: tuple[str, str] = ("finger_1_slide", "finger_2_slide")
    actuators: tuple[str, str] = ("finger_1_servo", "finger_2_servo")
    palm_geom: str = "palm"
    pad_geoms: tuple[str, str] = ("finger_1_pad", "finger_2_pad")
    shank_geoms: tuple[str, str] = ("finger_1_shank", "finger_2_shank")


NAMES = GripperNames()


def add_gripper(spec: mujoco.MjSpec, gripper: Gripper,
                physics: GripperPhysics = GripperPhysics()) -> GripperNames:
    """Add the mocap target, the free gripper, its fingers, servos and equalities to `spec`.

    The gripper starts at the world origin; set its free joint's qpos (and the mocap pose) to
    place it. Geom groups: 1 (gripper).

    Returns:
      the element names (`NAMES`).
    """
    g, p, n = gripper, physics, NAMES
    spec.worldbody.add_body(name=n.target, mocap=True)
    palm = spec.worldbody.add_body(name=n.body, gravcomp=1.0)
    palm.add_freejoint(name="gripper_free")
    palm_size = np.asarray(g.palm_size, float)
    palm.add_geom(name=n.palm_geom, type=mujoco.mjtGeom.mjGEOM_BOX, size=palm_size / 2,
                  pos=[0, 0, -g.finger_length - palm_size[2] / 2], mass=p.palm_mass,
                  friction=[p.finger_friction, 0.005, 0.0001], contype=GRIPPER_CONTYPE, conaffinity=0,
                  group=1, rgba=[0.3, 0.3, 0.35, 1])
    pad_size = np.array([g.finger_thickness, g.pad_width, g.pad_height])
    shank_len = g.finger_length - g.pad_height / 2
    shank_size = np.array([g.finger_thickness, g.pad_width, shank_len])
    pad_vol, shank_vol = np.prod(pad_size), np.prod(shank_size)
    pad_mass = p.finger_mass * pad_vol / (pad_vol + shank_vol)
    for k, sign in enumerate((-1.0, 1.0)):  # finger 1 at -x closes along +x
        finger = palm.add_body(name=n.fingers[k], gravcomp=1.0)
        finger.add_joint(name=n.joints[k], type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[-sign, 0, 0],
                         range=[0.0, g.stroke / 2], damping=0.0, armature=0.0)
        x_pad = sign * (g.stroke / 2 + g.finger_thickness / 2)
        finger.add_geom(name=n.pad_geoms[k], type=mujoco.mjtGeom.mjGEOM_BOX, size=pad_size / 2,
                        pos=[x_pad, 0, 0], mass=pad_mass, priority=1, condim=4,
                        friction=[pad_friction(p.pad_friction), p.torsional_friction, 0.0001],
                        solref=list(p.pad_solref), solimp=list(p.pad_solimp),
                        contype=GRIPPER_CONTYPE, conaffinity=0, group=1, rgba=[0.1, 0.1, 0.1, 1])
        finger.add_geom(name=n.shank_geoms[k], type=mujoco.mjtGeom.mjGEOM_BOX, size=shank_size / 2,
                        pos=[x_pad + sign * p.shank_recess, 0, -g.pad_height / 2 - shank_len / 2],
                        mass=p.finger_mass - pad_mass, priority=1, condim=3,
                        friction=[p.finger_friction, 0.005, 0.0001],
                        solref=list(p.pad_solref), solimp=list(p.pad_solimp),
                        contype=GRIPPER_CONTYPE, conaffinity=0, group=1, rgba=[0.6, 0.6, 0.65, 1])
        act = spec.add_actuator(name=n.actuators[k], target=n.joints[k],
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=p.servo_kp, kv=p.servo_kv)
        act.ctrllimited = True
        act.ctrlrange = [0.0, g.stroke / 2]
        act.forcelimited = True
        act.forcerange = [-p.grip_force, p.grip_force]
    weld = spec.add_equality(name="gripper_weld", type=mujoco.mjtEq.mjEQ_WELD,
                             objtype=mujoco.mjtObj.mjOBJ_BODY, name1=n.body, name2=n.target)
    weld.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], float)  # anchor, relpose identity, torquescale
    weld.solref = list(p.weld_solref)
    couple = spec.add_equality(name="finger_coupling", type=mujoco.mjtEq.mjEQ_JOINT,
                               objtype=mujoco.mjtObj.mjOBJ_JOINT, name1=n.joints[1], name2=n.joints[0])
    couple.data = np.array([0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], float)  # q2 = q1
    return n


def gripper_spec(gripper: Gripper, physics: GripperPhysics = GripperPhysics()) -> mujoco.MjSpec:
    """The gripper alone in an empty world (for viewing: `spec.compile()`, `spec.to_xml()`)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"{gripper.name}_physical"
    add_gripper(spec, gripper, physics)
    return spec


def opening(gripper: Gripper, q1, q2):
    """Pad-to-pad opening, m, from the finger joint positions (closing travel, m)."""
    return gripper.stroke - np.asarray(q1) - np.asarray(q2)


__all__ = [
    "GRIPPER_CONTYPE", "GripperNames", "GripperPhysics", "MIN_PAD_FRICTION", "NAMES",
    "WORLD_CONAFFINITY", "WORLD_CONTYPE", "add_gripper", "gripper_spec", "opening", "pad_friction"
]
