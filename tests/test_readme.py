"""README.md's Python examples run as written and print what they claim (`# prints: ...`)."""

import contextlib
import io
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_python_examples():
    assert BLOCKS


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs_and_prints_its_claims(index):
    code = BLOCKS[index]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, f"README.md python block {index}", "exec"), {"__name__": "__readme__"})
    printed = out.getvalue()
    for claim in re.findall(r"# prints: (.*)", code):
        assert claim.strip() in printed, f"README claims {claim.strip()!r}; it printed:\n{printed}"


def _public_modules():
    import pkgutil

    import jaxzms

    # The CLI is an entry point, not an API (and its size is budgeted: test_architecture).
    return [m.name for m in pkgutil.walk_packages(jaxzms.__path__, "jaxzms.")
            if not any(part.startswith("_") for part in m.name.split(".")) and m.name != "jaxzms.cli"]


@pytest.mark.parametrize("name", _public_modules())
def test_every_public_module_has_an_all_of_names_it_defines(name):
    import ast
    import importlib.util

    path = Path(importlib.util.find_spec(name).origin)
    tree = ast.parse(path.read_text())
    listed = [ast.literal_eval(node.value) for node in tree.body if isinstance(node, ast.Assign)
              and any(getattr(t, "id", None) == "__all__" for t in node.targets)]
    assert listed, f"{name} has no __all__"
    defined = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    defined |= {t.id for n in tree.body if isinstance(n, ast.Assign)
                for t in n.targets if isinstance(t, ast.Name)}
    defined |= {n.target.id for n in tree.body
                if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)}
    defined |= {a.asname or a.name.split(".")[0] for n in tree.body
                if isinstance(n, (ast.Import, ast.ImportFrom)) for a in n.names}
    if path.name == "__init__.py":  # a package may list its submodules
        defined |= {p.stem for p in path.parent.glob("*.py")}
        defined |= {p.name for p in path.parent.iterdir() if p.is_dir()}
    missing = [x for x in listed[0] if x not in defined]
    assert not missing, f"{name}.__all__ lists names it does not define: {missing}"
