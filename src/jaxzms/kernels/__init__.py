"""The JAX kernels: pure functions of fixed-shape arrays and masks; they jit and vmap.

Nothing here imports sim, io, viewer or cli.
"""
