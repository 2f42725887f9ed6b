"""Rankers, one module per ranker (each exposes `RANKER`); the registry names them."""

__all__ = [  # the submodules
    "locomo", "random_feasible"
]
