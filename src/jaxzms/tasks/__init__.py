"""The jobs behind the CLI, as library functions: grasp trials and their files, clutter
clearing, and the folder-writing jobs of every subcommand.

    trials      the planner's grasps executed in physics; trials.csv, summary.json, replay
    clearing    scan -> plan -> execute -> rescan until the bench is empty (VGN / GIGA protocol)
    jobs        one function per subcommand: inputs in, output folder written, rows to print
"""

__all__ = [  # the submodules
    "clearing", "jobs", "trials"
]


def __getattr__(name: str):
    """`jaxzms.<package>.<submodule>` after `import jaxzms`: a submodule named in `__all__` is
    imported on first access (PEP 562), so `jaxzms.kernels.locomo` works without its own import."""
    if name in __all__:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
