"""Lazy submodules for the packages' `__init__` (PEP 562)."""

from __future__ import annotations

import importlib


def submodule_getattr(package: str, names):
    """A module `__getattr__` for `package`: a submodule named in `names` is imported on first
    access, so `jaxzms.kernels.locomo` resolves after `import jaxzms` without its own import."""
    names = frozenset(names)

    def __getattr__(name: str):
        if name in names:
            return importlib.import_module(f"{package}.{name}")
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__


__all__ = ["submodule_getattr"]
