"""Closed triangle meshes shaped like the thesis's test objects, generated with NumPy.

Every mesh stands on z = 0 and is centred on the z axis; units are metres. MuJoCo loads the
OBJ files written by `write_obj`; rays hit the real triangles (concave shapes included).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from jaxzms.io.atomic import atomic_open

Mesh = tuple[np.ndarray, np.ndarray]  # vertices (V, 3) float, faces (F, 3) int, outward CCW


def revolve(profile: np.ndarray, segments: int = 48) -> Mesh:
    """Surface of revolution about z of a closed (r, z) polyline given counter-clockwise.

    Points with r == 0 become single pole vertices, so the mesh is closed.
    """
    theta = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    verts, ring_index = [], []
    for r, z in profile:
        if r == 0:
            ring_index.append([len(verts)] * segments)
            verts.append((0.0, 0.0, z))
        else:
            ring_index.append(list(range(len(verts), len(verts) + segments)))
            verts.extend(zip(r * np.cos(theta), r * np.sin(theta), np.full(segments, z)))
    faces = []
    for a, b in zip(ring_index, ring_index[1:] + ring_index[:1]):
        for s in range(segments):
            t = (s + 1) % segments
            quad = (a[s], a[t], b[t], b[s])
            for tri in ((quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3])):
                if len(set(tri)) == 3:
                    faces.append(tri)
    return np.asarray(verts, float), np.asarray(faces, int)


def extrude(polygon: np.ndarray, height: float) -> Mesh:
    """Prism of a simple polygon (K, 2), given counter-clockwise, from z = 0 to z = height."""
    k = len(polygon)
    verts = np.concatenate(
        [np.column_stack([polygon, np.zeros(k)]), np.column_stack([polygon, np.full(k, height)])]
    )
    centre = polygon.mean(axis=0)
    verts = np.concatenate([verts, [[*centre, 0.0], [*centre, height]]])
    bottom, top = 2 * k, 2 * k + 1
    faces = []
    for i in range(k):
        j = (i + 1) % k
        faces += [(i, j, k + j), (i, k + j, k + i), (bottom, j, i), (top, k + i, k + j)]
    return verts, np.asarray(faces, int)


def box(size) -> Mesh:
    """Axis-aligned box of the given (x, y, z) size standing on z = 0."""
    sx, sy, sz = np.asarray(size, float) / 2
    v = np.array([[x, y, z] for z in (0, 2 * sz) for y in (-sy, sy) for x in (-sx, sx)], float)
    f = [(0, 2, 3), (0, 3, 1), (4, 5, 7), (4, 7, 6), (0, 1, 5), (0, 5, 4),
         (2, 6, 7), (2, 7, 3), (0, 4, 6), (0, 6, 2), (1, 3, 7), (1, 7, 5)]
    return v, np.asarray(f, int)


def merge(*meshes: Mesh) -> Mesh:
    """One mesh made of several (they may intersect; rays see the outer surface)."""
    verts, faces, offset = [], [], 0
    for v, f in meshes:
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def moved(mesh: Mesh, offset=(0, 0, 0), yaw: float = 0.0, pitch: float = 0.0) -> Mesh:
    """Rotate about y (pitch), then z (yaw), then translate."""
    v, f = mesh
    cp, sp, cy, sy = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return v @ (rz @ ry).T + np.asarray(offset, float), f


def soda_can(radius: float = 0.033, height: float = 0.122) -> Mesh:
    """A soda can, 66 x 122 mm: cylinder with bevelled rims."""
    b = 0.004
    profile = [(0, 0), (radius - b, 0), (radius, b), (radius, height - b), (radius - b, height), (0, height)]
    return revolve(np.array(profile), 64)


def bowl(radius: float = 0.08, height: float = 0.06, wall: float = 0.005) -> Mesh:
    """A bowl: a spherical-ish shell with a foot ring, open at the top."""
    t = np.linspace(0, np.pi / 2, 12)
    outer = [(0.035 + (radius - 0.035) * np.sin(a), height * (1 - np.cos(a))) for a in t]
    inner = [
        ((0.035 + (radius - wall - 0.035) * np.sin(a)), wall + (height - wall) * (1 - np.cos(a)))
        for a in t[::-1]
    ]
    profile = [(0, 0), *outer, (radius, height), *inner, (0, wall)]
    return revolve(np.array(profile), 64)


def cube(edge: float = 0.05) -> Mesh:
    """A cube of the given edge."""
    return box((edge, edge, edge))


def two_cubes(edge: float = 0.05) -> Mesh:
    """Two cubes side by side, one turned 30 degrees (the thesis's cubes scene)."""
    return merge(moved(cube(edge), (-0.045, 0, 0)), moved(cube(edge), (0.045, 0.01, 0), yaw=np.pi / 6))


def mug(radius: float = 0.04, height: float = 0.095, wall: float = 0.004) -> Mesh:
    """A mug: a cup shell and a handle of 8 boxes along a half ring."""
    profile = [
        (0, 0),
        (radius, 0),
        (radius, height),
        (radius - wall, height),
        (radius - wall, wall),
        (0, wall),
    ]
    cup = revolve(np.array(profile), 64)
    parts = [cup]
    for a in np.linspace(-np.pi / 2, np.pi / 2, 8):
        c = (radius + 0.022 * np.cos(a), 0, height / 2 + 0.03 * np.sin(a))
        v, f = box((0.012, 0.012, 0.014))
        v = v - [0, 0, 0.007]
        parts.append(moved((v, f), c, pitch=-a))
    return merge(*parts)


def door_handle() -> Mesh:
    """A lever door handle: a round rose plate, a neck and a 12 cm lever with a rounded end."""
    rose = revolve(np.array([(0, 0), (0.03, 0), (0.03, 0.01), (0, 0.01)]), 48)
    neck = moved(revolve(np.array([(0, 0), (0.01, 0), (0.01, 0.05), (0, 0.05)]), 32), (0, 0, 0.01))
    lever = moved(box((0.12, 0.022, 0.016)), (0.055, 0, 0.045))
    end = moved(revolve(np.array([(0, 0), (0.013, 0), (0.013, 0.016), (0, 0.016)]), 32), (0.115, 0, 0.045))
    return merge(rose, neck, lever, end)


def gear(radius: float = 0.05, teeth: int = 16, depth: float = 0.008, thickness: float = 0.02) -> Mesh:
    """A spur gear with square-ish teeth, extruded."""
    angles = np.linspace(0, 2 * np.pi, teeth * 4, endpoint=False)
    r = np.tile([radius - depth, radius - depth, radius, radius], teeth)
    return extrude(np.column_stack([r * np.cos(angles), r * np.sin(angles)]), thickness)


def disk(radius: float = 0.1, thickness: float = 0.01) -> Mesh:
    """A flat disk."""
    return revolve(np.array([(0, 0), (radius, 0), (radius, thickness), (0, thickness)]), 96)


def drill() -> Mesh:
    """A cordless drill lying on its side: body, motor housing, chuck and grip with battery."""
    battery = box((0.08, 0.07, 0.03))
    grip = moved(box((0.035, 0.04, 0.1)), (0, 0, 0.03))
    housing = moved(
        revolve(np.array([(0, 0), (0.03, 0), (0.03, 0.14), (0, 0.14)]), 40),
        (-0.05, 0, 0.155),
        pitch=np.pi / 2,
    )
    chuck = moved(
        revolve(np.array([(0, 0), (0.015, 0), (0.012, 0.04), (0, 0.04)]), 32),
        (0.09, 0, 0.155),
        pitch=np.pi / 2,
    )
    return merge(battery, grip, housing, chuck)


OBJECTS = {
    "soda_can": soda_can,
    "bowl": bowl,
    "cube": cube,
    "two_cubes": two_cubes,
    "mug": mug,
    "door_handle": door_handle,
    "gear": gear,
    "disk": disk,
    "drill": drill,
}
"""Generators of the thesis's test objects, by name."""


def load_mesh(path) -> Mesh:
    """Vertices (V, 3) float and faces (F, 3) int of an OBJ / STL / PLY file, duplicate
    vertices merged (trimesh, processed): the one mesh loader of jaxzms."""
    import trimesh

    mesh = trimesh.load(Path(path), force="mesh", process=True)
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int)


@functools.cache
def mesh_vertices(path: Path) -> np.ndarray:
    """(V, 3) vertices of a mesh file in its own frame, metres (cached by path)."""
    return load_mesh(Path(path))[0]


def write_obj(path, mesh: Mesh) -> Path:
    """Write a mesh as Wavefront OBJ (atomically)."""
    v, f = mesh
    with atomic_open(path, "w") as out:
        out.write("# generated by jaxzms.sim.meshes\n")
        np.savetxt(out, v, fmt="v %.6f %.6f %.6f")
        np.savetxt(out, f + 1, fmt="f %d %d %d")
    return Path(path)


def sample_surface(mesh: Mesh, n: int, seed=0) -> np.ndarray:
    """(n, 3) points uniform by area on the mesh's triangles (for ground-truth distances)."""
    v, f = mesh
    rng = np.random.default_rng(seed)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    tri = rng.choice(len(f), size=n, p=area / area.sum())
    u, w = rng.random((2, n))
    flip = u + w > 1
    u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
    return a[tri] + u[:, None] * (b[tri] - a[tri]) + w[:, None] * (c[tri] - a[tri])


__all__ = [
    "OBJECTS", "bowl", "box", "cube", "disk", "door_handle", "drill", "extrude", "gear", "merge",
    "moved", "mug", "revolve", "sample_surface", "soda_can", "two_cubes", "write_obj"
]
