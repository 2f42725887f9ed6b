"""The `jaxzms` command line: one subcommand per job (`jaxzms --help` lists them).

Parsing and printing only: every job is a library function (`jaxzms.tasks.jobs`,
`jaxzms.sweeps.zms_sweep`, `jaxzms.sweeps.outcome`, `jaxzms.viewer`) that the experiments call
too. A subcommand's options are the
library's own config dataclasses where it has them (`CloudConfig`, `ZmsConfig`, `GraspConfig`,
`scene_registry.SceneChoice`): tyro reads their fields, defaults and attribute docstrings, so a
flag has one default, one help text and one meaning in every command. Errors of the library
(bad input, missing files, capacities that cannot grow) reach `main`, which turns them into one
line and a non-zero exit.

The subcommands live in `cli.clouds` (demo, zms, voxel, scan, sweep, cloud, view) and
`cli.grasps` (grasp, trial, trial-sweep, clear); `cli.common` holds the console and tables.
"""

from __future__ import annotations

import os
import sys

import tyro

from jaxzms.cli.clouds import cloud, demo, scan, sweep, view, voxel, zms
from jaxzms.cli.grasps import clear, grasp, trial, trial_sweep

SUBCOMMANDS = {"scan": scan, "cloud": cloud, "sweep": sweep, "grasp": grasp, "trial": trial,
               "trial-sweep": trial_sweep, "clear": clear, "view": view, "demo": demo, "zms": zms,
               "voxel": voxel}

TRACEBACK_ENV = "JAXZMS_TRACEBACK"
"""Set to 1 to see the full traceback of an error the CLI would print as one line."""


def main(args: list[str] | None = None) -> None:
    """Entry point of the `jaxzms` command: errors of the library become one line and exit 1.
    JAX's persistent compilation cache is on (`jaxzms.common.compile.enable_compile_cache`:
    `JAXZMS_COMPILE_CACHE`, default ~/.cache/jaxzms/xla, `off` disables it)."""
    from jaxzms.cloud.capacity import CapacityError
    from jaxzms.common.compile import enable_compile_cache

    argv = sys.argv[1:] if args is None else list(args)
    name = next((a for a in argv if a in SUBCOMMANDS), "")
    enable_compile_cache()
    try:
        tyro.extras.subcommand_cli_from_dict(
            SUBCOMMANDS, args=argv, config=(tyro.conf.OmitArgPrefixes,),
            description="jaxzms: point clouds and Zero Moment Shift (ZMS) in JAX. Pick a subcommand.")
    except (OSError, ValueError, KeyError, CapacityError) as err:
        if os.environ.get(TRACEBACK_ENV) == "1":
            raise
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        raise SystemExit(f"jaxzms {name}: {message}".replace("  ", " ")) from None


__all__ = ["SUBCOMMANDS", "TRACEBACK_ENV", "main"]
