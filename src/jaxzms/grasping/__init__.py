"""Grasping: one seam for grasp types and rankers.

    sensed scene -> candidate generators (`candidates/`, one module per grasp type)
      -> shared feasibility tests (`feasibility`) -> rankers (`rankers/`) -> GraspSet
      -> trials on the true objects (`jaxzms.tasks.trials`, `jaxzms.sim.execution`)

`registry` names the types and rankers; `protocol` holds the types that flow between them.
"""

from jaxzms.grasping.config import HOST_CHOSEN, GraspConfig
from jaxzms.grasping.feasibility import COLLISION_BATCH, REASONS, SAME_ANGLE_DEG, Reject
from jaxzms.grasping.files import gripper_boxes, load_grasps, write_grasp_meshes
from jaxzms.grasping.protocol import Candidates, GraspSet, GraspType, Ranker, SensedScene
from jaxzms.grasping.ranking import rank_grasps, rank_grasps_batch
from jaxzms.grasping.sensing import UNKNOWN_VOXEL, prepare_cloud, sense, unknown_space

__all__ = [
    "COLLISION_BATCH", "HOST_CHOSEN", "REASONS", "SAME_ANGLE_DEG", "Candidates", "GraspConfig", "GraspSet",
    "GraspType", "Ranker", "Reject", "SensedScene", "gripper_boxes", "load_grasps", "prepare_cloud",
    "rank_grasps", "rank_grasps_batch", "sense", "write_grasp_meshes", "UNKNOWN_VOXEL", "unknown_space",
]
