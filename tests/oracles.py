"""Independent reference implementations (NumPy / SciPy), used only by the tests."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def voxel_grid_dict(points: np.ndarray, leaf: float) -> dict[tuple[int, int, int], np.ndarray]:
    """PCL VoxelGrid by a Python dict: voxel floor(p * (1.0f / leaf)) in float32 -> centroid (float64)."""
    pts = np.asarray(points, np.float32)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    inv = np.float32(1.0) / np.float32(leaf)
    idx = np.floor(pts * inv).astype(np.int64)
    groups: dict[tuple[int, int, int], list] = {}
    for key, p in zip(map(tuple, idx), pts.astype(np.float64)):
        groups.setdefault(key, []).append(p)
    return {k: np.mean(v, axis=0) for k, v in groups.items()}


AMBIGUITY = 1e-6
"""Relative shell |d - rho| <= AMBIGUITY * rho where float32 and float64 may disagree on membership."""


def ambiguous_balls(points: np.ndarray, radius: float, valid: np.ndarray | None = None) -> np.ndarray:
    """(N,) True where some point lies so near the ball's sphere that float32 rounding decides it.

    The kernel tests |p - X|^2 <= rho^2 in float32 (as PCL does); this oracle works in float64.
    Both are right; they can differ only for such balls, so comparisons skip them.
    """
    pts = np.asarray(points, np.float64)
    use = np.all(np.isfinite(pts), axis=1)
    if valid is not None:
        use &= valid
    out = np.zeros(len(pts), bool)
    if use.any():
        tree = cKDTree(pts[use])
        hi = tree.query_ball_point(pts[use], radius * (1 + AMBIGUITY), return_length=True)
        lo = tree.query_ball_point(pts[use], radius * (1 - AMBIGUITY), return_length=True)
        out[use] = hi != lo
    return out


def ball_zms(points: np.ndarray, radius: float, valid: np.ndarray | None = None):
    """ZMS by SciPy cKDTree ball queries in float64: (shift (N,3), count (N,)); zeros where invalid."""
    pts = np.asarray(points, np.float64)
    use = np.all(np.isfinite(pts), axis=1)
    if valid is not None:
        use &= valid
    shift = np.zeros_like(pts)
    count = np.zeros(len(pts), np.int64)
    if not use.any():
        return shift, count
    sub = pts[use]
    tree = cKDTree(sub)
    # Membership is decided in float64 here and in float32 by the kernel: they can differ only
    # for a point within ~1e-7 relative of the sphere, which random data practically never has.
    lists = tree.query_ball_point(sub, radius)
    sh = np.array([sub[ix].mean(axis=0) for ix in lists]) - sub
    shift[use] = sh
    count[use] = [len(ix) for ix in lists]
    return shift, count


def brute_zms(points: np.ndarray, radius: float):
    """ZMS by N x N distances in float64 (small clouds only)."""
    pts = np.asarray(points, np.float64)
    d2 = np.sum((pts[:, None, :] - pts[None, :, :]) ** 2, axis=-1)
    inside = d2 <= radius**2
    count = inside.sum(1)
    moment = (inside[:, :, None] * pts[None]).sum(1) / count[:, None]
    return moment - pts, count


def lzf_compress(data: bytes) -> bytes:
    """A small greedy LZF compressor (liblzf's format) to make binary_compressed test files."""
    out = bytearray()
    lit = bytearray()
    i, n = 0, len(data)
    table: dict[bytes, int] = {}

    def flush():
        while lit:
            chunk = lit[:32]
            out.append(len(chunk) - 1)
            out.extend(chunk)
            del lit[:32]

    while i < n:
        key = data[i : i + 3]
        ref = table.get(key) if len(key) == 3 else None
        table[key] = i
        if ref is not None and i - ref - 1 < 8192:
            length = 3
            while i + length < n and length < 264 and data[ref + length] == data[i + length]:
                length += 1
            flush()
            off = i - ref - 1
            l2 = length - 2
            if l2 < 7:
                out.append((l2 << 5) | (off >> 8))
            else:
                out.append((7 << 5) | (off >> 8))
                out.append(l2 - 7)
            out.append(off & 255)
            i += length
        else:
            lit.append(data[i])
            i += 1
    flush()
    return bytes(out)


def ur5_dh_fk(q, d, a, alpha) -> np.ndarray:
    """4x4 transform of DH frame 6 in DH frame 0 by the textbook standard-DH product."""
    out = np.eye(4)
    for t, di, ai, al in zip(q, d, a, alpha):
        ct, st, ca, sa = np.cos(t), np.sin(t), np.cos(al), np.sin(al)
        out = out @ np.array([[ct, -st * ca, st * sa, ai * ct], [st, ct * ca, -ct * sa, ai * st],
                              [0, sa, ca, di], [0, 0, 0, 1]])
    return out
