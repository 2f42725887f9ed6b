"""Shared test setup: CPU only, the test helpers on sys.path, and the one `rng` fixture.

Every test that draws random data takes the `rng` fixture: a `np.random.Generator` seeded from
fresh entropy on each run (so every run tries new clouds), or from the integer in the
environment variable JAXZMS_TEST_SEED when that is set. A failing test's report carries a
section "rng seed: N (rerun with JAXZMS_TEST_SEED=N)", which reproduces its data exactly:

    JAXZMS_TEST_SEED=N .venv/bin/python -m pytest 'tests/kernels/test_zms.py::the_test[param]'

Tests that need seed integers (for a library function's `seed=`) draw them from `rng`
(`int(rng.integers(2**31))`), so they replay from the same seed. Hypothesis tests keep
hypothesis's own seeding (and its own failure report); fixed seeds remain where a test wants
a fixed, known answer.
"""

import os
import sys

import numpy as np
import pytest

# Tests run on the CPU (CI has no GPU) and must not grab all host memory.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
# The CLI's in-process runs would turn JAX's persistent compile cache on for the rest of the
# session; reading back, in the same process, an executable it wrote there crashed jaxlib's
# CPU client (a segfault in compilation_cache.get_executable_and_time, test_zms, 2026-12-18).
# Tests of the cache itself give their own folder, in a subprocess.
os.environ.setdefault("JAXZMS_COMPILE_CACHE", "off")
sys.path.insert(0, os.path.dirname(__file__))

SEED_ENV = "JAXZMS_TEST_SEED"
"""Environment variable: an integer seed for every test's `rng` (unset or empty: fresh entropy)."""

_SEED = pytest.StashKey[int]()


def fixed_seed() -> int | None:
    """The seed JAXZMS_TEST_SEED asks for, or None."""
    text = os.environ.get(SEED_ENV, "").strip()
    if not text:
        return None
    try:
        seed = int(text, 0)
    except ValueError:
        raise pytest.UsageError(f"{SEED_ENV}={text!r}: expected a non-negative integer") from None
    if seed < 0:
        raise pytest.UsageError(f"{SEED_ENV}={text!r}: expected a non-negative integer")
    return seed


def pytest_report_header(config):
    seed = fixed_seed()
    return f"rng: every test's rng from {SEED_ENV}={seed}" if seed is not None else \
        f"rng: fresh seeds (a failing test reports its own; rerun with {SEED_ENV}=N)"


@pytest.fixture
def rng(request) -> np.random.Generator:
    """A `np.random.Generator` for this test; its seed is reported if the test fails."""
    seed = fixed_seed()
    if seed is None:
        seed = int(np.random.SeedSequence().entropy % 2**63)
    request.node.stash[_SEED] = seed
    return np.random.default_rng(seed)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    seed = item.stash.get(_SEED, None)
    if seed is not None and report.failed:
        text = f"rng seed: {seed} (rerun with {SEED_ENV}={seed})"
        if hasattr(report.longrepr, "addsection"):  # shown with the traceback, whatever --show-capture
            report.longrepr.addsection("rng seed", text)
        else:  # --tb=line / native: a report section, as captured output is
            report.sections.append(("rng seed", text))
    return report


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's in-memory compiled programs after each test module: the whole suite in one
    process held hundreds of them, and late compiles crashed inside XLA's CPU compiler
    (a segfault in backend_compile_and_load in test_zms, 2026-12-18)."""
    yield
    if os.environ.get("JAXZMS_TEST_KEEP_COMPILED"):
        return
    import jax

    jax.clear_caches()
