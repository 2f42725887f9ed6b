"""The jobs behind the CLI, as library functions: grasp trials and their files, clutter
clearing, and the folder-writing jobs of every subcommand.

    trials      the planner's grasps executed in physics; trials.csv, summary.json, replay
    clearing    scan -> plan -> execute -> rescan until the bench is empty (VGN / GIGA protocol)
    jobs        one function per subcommand: inputs in, output folder written, rows to print
"""

__all__ = [  # the submodules
    "clearing", "jobs", "trials"
]


from jaxzms.common.lazy import submodule_getattr  # noqa: E402

__getattr__ = submodule_getattr(__name__, __all__)
