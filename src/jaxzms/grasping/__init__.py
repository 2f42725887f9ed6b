"""Grasping: the one planner and its parts.

    `planner.plan` (every command's policy): sensed scene
      -> candidate generators (`candidates/`, one module per grasp type; their declared retries
         and fallbacks) -> shared feasibility tests (`feasibility`) -> rankers (`rankers/`)
      -> rerankers that see the sensed scene (`rerankers/`: verified, refine) -> GraspSet
      -> trials on the true objects (`jaxzms.tasks.trials`, `jaxzms.sim.execution`)

`registry` names the types, rankers and rerankers (and each command's planner); `protocol` holds
the types that flow between them; `ranking.rank_grasps` ranks one type on one cloud.
"""

from jaxzms.grasping.config import HOST_CHOSEN, GraspConfig
from jaxzms.grasping.feasibility import COLLISION_BATCH, REASONS, SAME_ANGLE_DEG, Reject
from jaxzms.grasping.files import gripper_boxes, load_grasps, write_grasp_meshes
from jaxzms.grasping.planner import PlanContext, PlannerConfig, plan
from jaxzms.grasping.protocol import Candidates, GraspSet, GraspType, Ranker, Reranker, SensedScene
from jaxzms.grasping.ranking import rank_grasps, rank_grasps_batch
from jaxzms.grasping.sensing import UNKNOWN_VOXEL, prepare_cloud, sense, unknown_space

__all__ = [
    "COLLISION_BATCH", "HOST_CHOSEN", "REASONS", "SAME_ANGLE_DEG", "Candidates", "GraspConfig",
    "GraspSet", "GraspType", "PlanContext", "PlannerConfig", "Ranker", "Reject", "Reranker", "plan",
    "SensedScene", "gripper_boxes", "load_grasps", "prepare_cloud", "rank_grasps", "rank_grasps_batch",
    "sense", "write_grasp_meshes", "UNKNOWN_VOXEL", "unknown_space"
]
