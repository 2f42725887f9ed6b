__all__ = [  # the submodules
    "gripper_model", "meshes", "physics_objects", "render", "scan", "scene", "trajectory", "trials",
    "worlds"
]
