__all__ = [
    "contact_buffers", "execution", "gripper_model", "layouts", "meshes", "physics_objects", "pool",
    "render", "rollouts", "scan", "scene", "scene_registry", "sensor", "trajectory", "trial_world", "worlds"
]
