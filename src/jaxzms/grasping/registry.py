"""The names of grasp types and rankers, and the modules that hold them.

Adding a grasp type is one module exposing `GRASP_TYPE` (a `protocol.GraspType`: see
`candidates/rim.py` for the smallest) plus one line in `GRASP_TYPES`; a ranker is one module
exposing `RANKER` plus one line in `RANKERS`. `jaxzms grasp --types` lists both; `--type` and
`--ranker` of `grasp`, `trial` and `clear` pick among them, and the type's name is the `type`
column of grasps.json and trials.csv. Modules are imported on first use.
"""

from __future__ import annotations

import importlib

from jaxzms.grasping.protocol import GraspType, Ranker

GRASP_TYPES: dict[str, str] = {
    "antipodal": "jaxzms.grasping.candidates.antipodal",
    "rim": "jaxzms.grasping.candidates.rim",
    "pinch": "jaxzms.grasping.candidates.pinch",
    "edge": "jaxzms.grasping.candidates.edge",
}
"""Grasp type name -> module exposing GRASP_TYPE (or the GraspType itself, registered at run
time)."""

RANKERS: dict[str, str] = {
    "locomo": "jaxzms.grasping.rankers.locomo",
    "random": "jaxzms.grasping.rankers.random_feasible",
}
"""Ranker name -> module exposing RANKER (or the Ranker itself)."""

DEFAULT_TYPE = "antipodal"
DEFAULT_RANKER = "locomo"


def _resolve(table: dict, name: str, attr: str, what: str):
    if name not in table:
        raise ValueError(f"unknown {what} {name!r}; choose from {sorted(table)}")
    entry = table[name]
    return getattr(importlib.import_module(entry), attr) if isinstance(entry, str) else entry


def grasp_type(name: str) -> GraspType:
    """The registered grasp type `name`."""
    return _resolve(GRASP_TYPES, name, "GRASP_TYPE", "grasp type")


def ranker(name: str) -> Ranker:
    """The registered ranker `name`."""
    return _resolve(RANKERS, name, "RANKER", "ranker")


def register_type(entry: GraspType | str, name: str | None = None) -> str:
    """Register a grasp type at run time (a GraspType, or a module path exposing GRASP_TYPE);
    returns its name."""
    name = name or (entry.name if isinstance(entry, GraspType) else grasp_type_of_module(entry).name)
    GRASP_TYPES[name] = entry
    return name


def register_ranker(entry: Ranker | str, name: str | None = None) -> str:
    """Register a ranker at run time (a Ranker or a module path exposing RANKER)."""
    name = name or (entry.name if isinstance(entry, Ranker) else importlib.import_module(entry).RANKER.name)
    RANKERS[name] = entry
    return name


def grasp_type_of_module(path: str) -> GraspType:
    return importlib.import_module(path).GRASP_TYPE


def type_names() -> list[str]:
    return list(GRASP_TYPES)


def ranker_names() -> list[str]:
    return list(RANKERS)


def describe() -> list[tuple[str, str, str]]:
    """(kind, name, description) of every registered grasp type and ranker."""
    return ([("type", n, grasp_type(n).description) for n in GRASP_TYPES]
            + [("ranker", n, ranker(n).description) for n in RANKERS])


__all__ = [
    "DEFAULT_RANKER", "DEFAULT_TYPE", "GRASP_TYPES", "RANKERS", "describe", "grasp_type",
    "grasp_type_of_module", "ranker", "ranker_names", "register_ranker", "register_type", "type_names"
]
