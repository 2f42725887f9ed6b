"""The names of grasp types, rankers and rerankers, the modules that hold them, and the
planner's defaults per command.

Adding a grasp type is one module exposing `GRASP_TYPE` (a `protocol.GraspType`: see
`candidates/rim.py` for the smallest) plus one line in `GRASP_TYPES`; a ranker is one module
exposing `RANKER` plus one line in `RANKERS`; a reranker one exposing `RERANKER` plus one line in
`RERANKERS` (or `register(entry)` at run time, for any of them). `jaxzms grasp --list` lists
them; `--types`, `--ranker` and `--rerank` of `grasp`, `trial`, `trial-sweep` and `clear` pick
among them, and a type's name is the `type` column of grasps.json and trials.csv. Modules are
imported on first use.
"""

from __future__ import annotations

import importlib

from jaxzms.grasping.protocol import GraspType, Ranker, Reranker

GRASP_TYPES: dict[str, str | GraspType] = {
    "antipodal": "jaxzms.grasping.candidates.antipodal",
    "rim": "jaxzms.grasping.candidates.rim",
    "pinch": "jaxzms.grasping.candidates.pinch",
    "edge": "jaxzms.grasping.candidates.edge",
}
"""Grasp type name -> module exposing GRASP_TYPE (or the GraspType itself, registered at run
time)."""

RANKERS: dict[str, str | Ranker] = {
    "locomo": "jaxzms.grasping.rankers.locomo",
    "random": "jaxzms.grasping.rankers.random_feasible",
}
"""Ranker name -> module exposing RANKER (or the Ranker itself)."""

RERANKERS: dict[str, str | Reranker] = {
    "verified": "jaxzms.grasping.rerankers.verified",
    "refine": "jaxzms.grasping.rerankers.refine",
    "rolling": "jaxzms.grasping.rerankers.rolling",
}
"""Reranker name -> module exposing RERANKER (or the Reranker itself)."""

DEFAULT_TYPES = ("antipodal",)
DEFAULT_RANKER = "locomo"

PLANNER_DEFAULTS: dict[str, dict] = {
    "grasp": {"fallbacks": False},
    "trial": {"rerank": ("verified",), "pool": 5},
    "trial-sweep": {"fallbacks": False},
    "clear": {"types": ("antipodal", "rim", "pinch", "edge"), "fallbacks": False},
}
"""Each command's planner (`planner.PlannerConfig` fields beyond its defaults): `trial` tries
the types' declared retries and fallbacks until 5 grasps are pooled and verifies the best
candidates in physics on the sensed model first; `grasp` and `trial-sweep` rank the type they
are given (a sweep row measures its own voxel size and rho), `clear` every type in turn (where
none finds a grasp it pushes).
`--fallbacks` / `--no-fallbacks` and the other flags override them."""

_KINDS = {GraspType: (GRASP_TYPES, "GRASP_TYPE", "grasp type"), Ranker: (RANKERS, "RANKER", "ranker"),
          Reranker: (RERANKERS, "RERANKER", "reranker")}


def _resolve(cls, name: str):
    table, attr, what = _KINDS[cls]
    if name not in table:
        hint = ""
        if cls is Ranker and name in RERANKERS:
            hint = f" ({name!r} is a reranker: --rerank {name})"
        raise ValueError(f"unknown {what} {name!r}{hint}; choose from {sorted(table)}")
    entry = table[name]
    return getattr(importlib.import_module(entry), attr) if isinstance(entry, str) else entry


def grasp_type(name: str) -> GraspType:
    """The registered grasp type `name`."""
    return _resolve(GraspType, name)


def ranker(name: str) -> Ranker:
    """The registered ranker `name`."""
    return _resolve(Ranker, name)


def reranker(name: str) -> Reranker:
    """The registered reranker `name`."""
    return _resolve(Reranker, name)


def register(entry: GraspType | Ranker | Reranker) -> str:
    """Register a grasp type, ranker or reranker at run time under its own name; returns it.
    Every command's `--types` / `--ranker` / `--rerank` then takes it."""
    for cls, (table, _, _) in _KINDS.items():
        if isinstance(entry, cls):
            table[entry.name] = entry
            return entry.name
    raise TypeError(f"expected a GraspType, Ranker or Reranker, got {type(entry).__name__}")


def describe() -> list[tuple[str, str, str]]:
    """(kind, name, description) of every registered grasp type, ranker and reranker."""
    return ([("type", n, grasp_type(n).description) for n in GRASP_TYPES]
            + [("ranker", n, ranker(n).description) for n in RANKERS]
            + [("reranker", n, reranker(n).description) for n in RERANKERS])


__all__ = [
    "DEFAULT_RANKER", "DEFAULT_TYPES", "GRASP_TYPES", "PLANNER_DEFAULTS", "RANKERS", "RERANKERS", "describe",
    "grasp_type", "ranker", "register", "reranker"
]
