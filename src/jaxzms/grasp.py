"""The grasp ranking's public names where experiments and user code import them
(`jaxzms.grasp.rank_grasps`, `GraspConfig`, `GraspSet`, ...): they live in `jaxzms.grasping`."""

from jaxzms.grasping import (
    COLLISION_BATCH,
    HOST_CHOSEN,
    REASONS,
    SAME_ANGLE_DEG,
    UNKNOWN_VOXEL,
    GraspConfig,
    GraspSet,
    Reject,
    gripper_boxes,
    load_grasps,
    prepare_cloud,
    rank_grasps,
    rank_grasps_batch,
    unknown_space,
    write_grasp_meshes,
)

__all__ = ["COLLISION_BATCH", "HOST_CHOSEN", "REASONS", "SAME_ANGLE_DEG", "GraspConfig", "GraspSet", "Reject",
           "gripper_boxes", "load_grasps", "prepare_cloud", "rank_grasps", "rank_grasps_batch",
           "unknown_space", "UNKNOWN_VOXEL", "write_grasp_meshes"]
