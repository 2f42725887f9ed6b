"""Rims and edges: LoCoMo's antipodal pairs on a finer sensed scene (2 mm leaf, rho 8 mm, 1024
anchors: experiment 06's bowl settings), which find the thin rims and edges that the default
leaf misses. Clearing tries it where the default type finds no feasible grasp.

On a wall (a bowl's, a cup's) the pair is the wall's inner and outer faces, whose normals point
away from each other along the closing line: the grasp closes across the wall with one finger
inside the bowl and one outside (tests/grasping/test_rim.py: on the library bowl upright, the best rim
grasp sits on the rim, 5 mm wide, fingers 36 mm and 118 mm from the axis, and holds in C MuJoCo;
the default leaf's antipodal type finds no feasible pair there). It needs both faces sensed;
a bowl upside down offers neither finger a way in, and gets none."""

from __future__ import annotations

import dataclasses

from jaxzms.grasping.candidates import antipodal
from jaxzms.grasping.config import GraspConfig
from jaxzms.grasping.protocol import GraspType

RIM = {"voxel_size": 0.002, "radius": 0.008, "num_anchors": 1024}
"""The fields the rim type sets on the config it is given."""


def configure(config: GraspConfig) -> GraspConfig:
    return dataclasses.replace(config, **RIM)


GRASP_TYPE = GraspType(
    name="rim", generate=antipodal.generate, configure=configure, refinable=True,
    description="antipodal pairs on rims and edges: 2 mm leaf, rho 8 mm, 1024 anchors")


__all__ = [
    "GRASP_TYPE", "RIM", "configure"
]
