"""The browser viewer (viser): clouds, ZM shifts, grasps, and trial replay.

    app         `jaxzms view`: the cloud, its ZM points and shifts, sliders that recompute
    replay      `jaxzms view TRIAL_DIR`: the trial world's meshes moved through the samples
"""

__all__ = [  # the submodules
    "app", "replay"
]


def __getattr__(name: str):
    """`jaxzms.<package>.<submodule>` after `import jaxzms`: a submodule named in `__all__` is
    imported on first access (PEP 562), so `jaxzms.kernels.locomo` works without its own import."""
    if name in __all__:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
