"""Layer 0 beside the kernels: NumPy/MuJoCo helpers every layer above may use.

    rotations   every rotation conversion, scalar-first quaternions (MuJoCo's functions)
    compile     compile-once helpers and JAX's persistent compilation cache
    units       unit and frame plausibility checks (`UnitsWarning`)
    lazy        the packages' lazy submodules (`jaxzms.kernels.locomo` after `import jaxzms`)
"""

__all__ = [  # the submodules
    "compile", "lazy", "rotations", "units"
]


from jaxzms.common.lazy import submodule_getattr  # noqa: E402

__getattr__ = submodule_getattr(__name__, __all__)
