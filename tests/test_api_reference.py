"""The API reference builds from the docstrings (pdoc), with pdoc's warnings as errors: every
package's `__all__` resolves, every module imports and gets a page.

Build it yourself: `python tests/test_api_reference.py build/api` (then open
build/api/index.html)."""

import os
import re
import sys
import warnings
from pathlib import Path

import pytest

pdoc = pytest.importorskip("pdoc")

SRC = Path(__file__).resolve().parents[1] / "src"
MODULES = sorted(".".join(p.relative_to(SRC).with_suffix("").parts).removesuffix(".__init__")
                 for p in (SRC / "jaxzms").rglob("*.py") if p.stem != "__main__")
"""What the reference documents: every module of jaxzms (`python -m jaxzms.cli` aside)."""

KNOWN_LIMITATION = re.compile(
    r"Error parsing type annotation ForwardRef\(.*\) for [\w.]+\.__init__\. Import of")
"""pdoc cannot evaluate the postponed annotations of a NamedTuple's generated __init__ (its
globals are the collections module's); the fields themselves are documented."""


def specs() -> list[str]:
    """The modules to name to pdoc: those their package's `__all__` does not list already (pdoc
    adds those itself, and names them twice otherwise)."""
    import importlib

    listed = set()
    for name in MODULES:
        if (SRC / name.replace(".", "/") / "__init__.py").exists():
            listed |= {f"{name}.{n}" for n in getattr(importlib.import_module(name), "__all__", ())}
    return [m for m in MODULES if m not in listed]


def build(out: Path) -> list[str]:
    """Write the reference into `out`; returns pdoc's warnings (the known limitation left out)."""
    os.environ.setdefault("PDOC_ALLOW_EXEC", "1")  # mujoco's glfw import probes its library in a subprocess
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*specs(), output_directory=out)
    return [str(w.message) for w in caught
            if "pdoc" in w.filename and not KNOWN_LIMITATION.search(str(w.message))]


def test_the_api_reference_builds_without_warnings(tmp_path):
    problems = build(tmp_path)
    assert not problems, "\n".join(problems)
    modules = set(MODULES)
    pages = {".".join(p.relative_to(tmp_path).with_suffix("").parts) for p in tmp_path.rglob("*.html")}
    assert modules <= pages, f"modules without a page: {sorted(modules - pages)}"
    text = (tmp_path / "jaxzms" / "grasping" / "planner.html").read_text()
    assert "PlannerConfig" in text and "the one grasp planner" in text.lower()


if __name__ == "__main__":
    found = build(Path(sys.argv[1] if len(sys.argv) > 1 else "build/api"))
    print("\n".join(found) or "built without warnings")
    sys.exit(1 if found else 0)
