"""Rerankers, one module per reranker (each exposes `RERANKER`): they see the sensed scene and
reorder a ranked `GraspSet`; the registry names them."""

__all__ = [  # the submodules
    "refine", "verified"
]
