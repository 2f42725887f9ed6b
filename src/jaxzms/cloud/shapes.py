"""Uniformly sampled analytic surfaces (NumPy), for demos, benchmarks and analytic checks.

Each sampler draws points uniformly by area, so the ZMS of a dense sample approaches its
analytic value (a sphere of radius R: |n_rho| = rho^2 / (4 R); a plane: 0).
"""

from __future__ import annotations

import numpy as np


def _rng(seed) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def sphere(n: int, radius: float = 0.05, center=(0.0, 0.0, 0.0), seed=0) -> np.ndarray:
    """(n, 3) float32 points uniform on a sphere."""
    v = _rng(seed).normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return (radius * v + np.asarray(center)).astype(np.float32)


def plane(n: int, size: float = 0.2, center=(0.0, 0.0, 0.0), seed=0) -> np.ndarray:
    """(n, 3) float32 points uniform on a square in the z = center[2] plane."""
    rng = _rng(seed)
    xy = rng.uniform(-size / 2, size / 2, size=(n, 2))
    return (np.column_stack([xy, np.zeros(n)]) + np.asarray(center)).astype(np.float32)


def cylinder(n: int, radius: float = 0.033, height: float = 0.122, center=(0.0, 0.0, 0.0),
             caps: bool = True, seed=0) -> np.ndarray:
    """(n, 3) float32 points uniform on a z-axis cylinder (side and, if caps, both discs).

    The defaults are a soda can, 66 x 122 mm, standing on z = center[2].
    """
    rng = _rng(seed)
    side = 2 * np.pi * radius * height
    cap = np.pi * radius**2 if caps else 0.0
    k = rng.choice(3, size=n, p=np.array([side, cap, cap]) / (side + 2 * cap))
    theta = rng.uniform(0, 2 * np.pi, n)
    r = np.where(k == 0, radius, radius * np.sqrt(rng.uniform(0, 1, n)))
    z = np.where(k == 0, rng.uniform(0, height, n), np.where(k == 1, 0.0, height))
    pts = np.column_stack([r * np.cos(theta), r * np.sin(theta), z])
    return (pts + np.asarray(center)).astype(np.float32)


def box(n: int, size=(0.05, 0.05, 0.05), center=(0.0, 0.0, 0.0), seed=0) -> np.ndarray:
    """(n, 3) float32 points uniform on the surface of an axis-aligned box."""
    rng = _rng(seed)
    sx, sy, sz = size
    areas = np.array([sy * sz, sy * sz, sx * sz, sx * sz, sx * sy, sx * sy])
    face = rng.choice(6, size=n, p=areas / areas.sum())
    u = rng.uniform(-0.5, 0.5, size=(n, 3)) * np.asarray(size)
    axis = face // 2
    sign = np.where(face % 2 == 0, -0.5, 0.5)
    u[np.arange(n), axis] = sign * np.asarray(size)[axis]
    return (u + np.asarray(center)).astype(np.float32)


def demo_scene(points_per_m2: float = 2e6, seed=0) -> np.ndarray:
    """A small tabletop-like cloud in base_link: a soda can, a ball and a cube, base frame."""
    rng = _rng(seed)
    can_area = 2 * np.pi * 0.033 * 0.122 + 2 * np.pi * 0.033**2
    parts = [
        cylinder(int(can_area * points_per_m2), center=(0.4, 0.0, 0.0), seed=rng),
        sphere(int(4 * np.pi * 0.04**2 * points_per_m2), 0.04, center=(0.5, 0.15, 0.04), seed=rng),
        box(int(6 * 0.05**2 * points_per_m2), (0.05, 0.05, 0.05), center=(0.55, -0.15, 0.025), seed=rng),
    ]
    return np.concatenate(parts)


def fibonacci_sphere(n: int, radius: float = 0.05, center=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(n, 3) float32 near-evenly spaced points on a sphere (golden-angle spiral, no noise)."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z**2)
    theta = np.pi * (1 + 5**0.5) * i
    pts = np.column_stack([r * np.cos(theta), r * np.sin(theta), z])
    return (radius * pts + np.asarray(center)).astype(np.float32)


__all__ = [
    "box", "cylinder", "demo_scene", "fibonacci_sphere", "plane", "sphere"
]
