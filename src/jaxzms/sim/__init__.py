"""The simulated workcell: the thesis's cell as MJCF, scan poses, rendering, the D435 sensor
model, clutter and settling, the gripper and the grasp trials' physics.

    scene, scene_registry, layouts, meshes       the workcell, named scenes, benchmark layouts
    scan_poses, render, sensor, scan             joint poses -> camera poses -> depth -> the sensor
    drops, settle_config, worlds, settle_mjx, rest, pool   clutter dropped and settled; pools
    gripper_specs, gripper_physics, physics_objects, trial_world   the gripper and trial model
    motion, rollouts, outcomes, execution, pushing, contact_buffers   trials and pushes
"""

__all__ = [  # the submodules
    "contact_buffers", "drops", "execution", "gripper_physics", "gripper_specs", "layouts",
    "meshes", "motion", "outcomes", "physics_objects", "pool", "pushing", "render", "rest",
    "rollouts", "scan", "scan_poses", "scene", "scene_registry", "sensor", "settle_config",
    "settle_mjx", "trial_world", "worlds"
]


from jaxzms.common.lazy import submodule_getattr  # noqa: E402

__getattr__ = submodule_getattr(__name__, __all__)
