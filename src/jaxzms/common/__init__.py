"""Layer 0 beside the kernels: NumPy/MuJoCo helpers every layer above may use.

    rotations   every rotation conversion, scalar-first quaternions (MuJoCo's functions)
    compile     compile-once helpers and JAX's persistent compilation cache
    units       unit and frame plausibility checks (`UnitsWarning`)
"""

__all__ = [  # the submodules
    "compile", "rotations", "units"
]
