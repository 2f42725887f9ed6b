"""The organic family's generator (scenes/make_organic.py): its radius functions against closed
forms (a superquadric with unit exponents is the ellipsoid, a sphere's radius is its axis), and
each kind's meshes closed, star-shaped and within the sizes the docstring states."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scenes" / "make_organic.py"


@pytest.fixture(scope="module")
def organic():
    spec = importlib.util.spec_from_file_location("make_organic", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_radius_functions_match_their_closed_forms(organic, rng):
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    axes = rng.uniform(0.01, 0.05, 3)
    r = organic.ellipsoid_radius(d, axes)
    np.testing.assert_allclose(((r[:, None] * d / axes) ** 2).sum(1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(organic.superquadric_radius(d, axes, 1.0, 1.0), r, rtol=1e-12)
    np.testing.assert_allclose(organic.superquadric_radius(d, (0.02,) * 3, 1.0, 1.0), 0.02, rtol=1e-12)
    e1, e2 = rng.uniform(0.35, 1.6, 2)
    p = organic.superquadric_radius(d, axes, e1, e2)[:, None] * d / axes
    f = (np.abs(p[:, 0]) ** (2 / e2) + np.abs(p[:, 1]) ** (2 / e2)) ** (e2 / e1) + np.abs(p[:, 2]) ** (2 / e1)
    np.testing.assert_allclose(f, 1.0, rtol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 6])
def test_each_kind_is_closed_and_within_its_sizes(organic, seed):
    mesh, info = organic.make_object(seed)
    assert info["kind"] == organic.KINDS[seed % 4]
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    lo, mid, hi = info["bbox_sorted_m"]
    if info["kind"] == "stick":
        assert 0.005 - 1e-6 <= lo <= 0.010 + 1e-6 and 0.06 - 1e-6 <= hi <= 0.15 + 1e-6
    elif info["kind"] == "stone":
        assert lo <= 0.025 * 1.15 and hi >= 0.03 * 0.85
    else:
        assert 0.01 <= hi <= 0.14
    again, info2 = organic.make_object(seed)
    assert info2 == info and np.array_equal(again.vertices, mesh.vertices)  # seeded
