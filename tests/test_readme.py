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
