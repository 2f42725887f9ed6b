"""Candidate generators, one module per grasp type (each exposes `GRASP_TYPE`); the registry
(`jaxzms.grasping.registry`) names them."""

__all__ = [  # the submodules
    "antipodal", "edge", "pinch", "rim"
]
