"""Layer 0 beside the kernels: NumPy/MuJoCo helpers every layer above may use.

    rotations   every rotation conversion, scalar-first quaternions (MuJoCo's functions)
    compile     compile-once helpers and JAX's persistent compilation cache
    units       unit and frame plausibility checks (`UnitsWarning`)
"""

__all__ = [  # the submodules
    "compile", "rotations", "units"
]


def __getattr__(name: str):
    """`jaxzms.<package>.<submodule>` after `import jaxzms`: a submodule named in `__all__` is
    imported on first access (PEP 562), so `jaxzms.kernels.locomo` works without its own import."""
    if name in __all__:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
