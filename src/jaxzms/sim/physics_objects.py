"""Objects as free rigid bodies for the grasp trials: mass, inertia and convex collision parts.

MuJoCo collides a mesh as its convex hull, which fills a mug or a bowl. A non-convex mesh is
therefore split: first into its connected components (the seed drill, door handle and mug handle
are unions of convex pieces), then any component that is not convex by CoACD (PyPI `coacd`),
each part becoming one convex mesh geom. Decompositions are cached on disk, keyed by the mesh's
file hash and the decomposition settings. Without `coacd` a non-convex component falls back to
its hull, with a warning.

Mass and inertia come from the mesh itself (volume x density, closed-mesh integrals), never from
the collision parts, so a decomposition's overlaps do not change the mass.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import warnings
from pathlib import Path

import mujoco
import numpy as np

from jaxzms.sim import meshes
from jaxzms.sim.gripper_physics import WORLD_CONAFFINITY, WORLD_CONTYPE

DENSITY = {
    "soda_can": 900.0,     # a full 355 ml can: 0.37 kg over its 0.41 l outline
    "bowl": 2000.0,        # stoneware shell: 0.35 kg
    "cube": 700.0,         # wooden block (beech / oak 650-750): 0.09 kg
    "two_cubes": 700.0,    # two wooden blocks
    "mug": 2400.0,         # ceramic (porcelain 2300-2500): 0.30 kg
    "door_handle": 3500.0,  # zinc-alloy lever, partly hollow: 0.33 kg
    "gear": 2700.0,        # aluminium: 0.36 kg
    "disk": 700.0,         # wooden disk: 0.22 kg
    "drill": 1800.0,       # cordless drill with battery, effective: 1.3 kg
}
"""Effective density, kg/m^3, of each seed object (mesh volume x density = a plausible mass)."""
DEFAULT_DENSITY = 1000.0
"""Density of a user mesh, kg/m^3 (water: plastics and filled containers are near it)."""
CONVEX_RATIO = 1.03
"""A component is convex when its hull's volume is within this factor of its own."""


@dataclasses.dataclass(frozen=True)
class ObjectPhysics:
    """Material of the objects (SI units).

    Attributes:
      density: kg/m^3 for every object; None: `DENSITY` by object name, else `DEFAULT_DENSITY`.
      friction: sliding friction of objects (bench contacts mix by max with `bench_friction`;
        pad contacts use the pad's, which has priority).
      bench_friction: sliding friction of the bench top (laminate / wood: 0.4-0.6).
      solimp: impedance (d0, dmax, width m, midpoint, power) of the objects' and the bench's
        contacts (pad contacts use the pad's). MuJoCo's default (0.9, 0.95, 0.001, 0.5, 2)
        left a 1.3 kg drill 1.5 mm deep in the bench, and settled clutter sank and crept by
        2-9 mm in the trials' first 0.2 s; dmax 0.999 holds resting objects to ~0.1 mm and
        the settled piles within 0.1 mm over those 0.2 s.
      decomposition: 'auto' (components, then CoACD where not convex; hull if coacd is missing),
        'coacd' (must be installed), or 'hull' (one convex hull per object).
      coacd_threshold: CoACD concavity threshold (smaller: more, tighter parts).
      max_parts: most convex parts per component (CoACD max_convex_hull).
      max_hull_vertices: vertices kept per convex part (MuJoCo maxhullvert; MJX's convex
        collision cost grows with it).
      cache_dir: decomposition cache folder (None: $JAXZMS_CACHE/convex or ~/.cache/jaxzms/convex).
    """

    density: float | None = None
    friction: float = 0.5
    bench_friction: float = 0.5
    solimp: tuple[float, float, float, float, float] = (0.99, 0.999, 0.001, 0.5, 2.0)
    decomposition: str = "auto"
    coacd_threshold: float = 0.05
    max_parts: int = 16
    max_hull_vertices: int = 32
    cache_dir: str | None = None

    def __post_init__(self):
        if self.density is not None and not (math.isfinite(self.density) and self.density > 0):
            raise ValueError(f"ObjectPhysics.density must be finite and > 0 (or None), got {self.density!r}")
        if self.decomposition not in ("auto", "coacd", "hull"):
            raise ValueError(f"decomposition must be 'auto', 'coacd' or 'hull', got {self.decomposition!r}")
        if self.max_hull_vertices < 4:
            raise ValueError("max_hull_vertices must be >= 4")
        d0, dmax, width = (tuple(self.solimp) + (0.0,) * 3)[:3]
        if len(self.solimp) != 5 or not (0 < d0 < 1 and 0 < dmax < 1 and width > 0):
            raise ValueError(f"solimp must be (d0, dmax, width, midpoint, power) with 0 < d0, dmax < 1 "
                             f"and width > 0, got {self.solimp!r}")

    def density_of(self, name: str) -> float:
        if self.density is not None:
            return self.density
        return DENSITY.get(name, DEFAULT_DENSITY)


@dataclasses.dataclass(frozen=True)
class MassProperties:
    """Rigid-body properties of a closed mesh of uniform density, in the mesh's frame.

    Attributes:
      volume: m^3; mass: kg; com: (3,) m; inertia: (3, 3) kg m^2 about the centre of mass.
    """

    volume: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray


def mass_properties(vertices, faces, density: float) -> MassProperties:
    """Volume, mass, centre of mass and inertia of a closed, outward-oriented triangle mesh.

    Signed tetrahedra from the origin to each face (Mirtich / Eberly's polyhedral integrals in
    their simple tetrahedral form). A mesh with a flipped orientation gives a negative volume and
    is turned round; the volume of an open mesh is that of the mesh closed through the origin.

    Args:
      vertices: (V, 3) m; faces: (F, 3) int; density: kg/m^3.
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, int)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))  # 6 x signed tetra volume
    vol = det.sum() / 6.0
    if vol < 0:
        det, vol = -det, -vol
    if vol <= 0:
        raise ValueError("mesh encloses no volume")
    com = (det[:, None] * (a + b + c)).sum(0) / (24.0 * vol)
    # Second moments of each tetra (0, a, b, c): integral of x_i x_j = det/120 (sum_k p_ki p_kj + S_i S_j).
    s = a + b + c
    second = (np.einsum("n,ni,nj->ij", det, a, a) + np.einsum("n,ni,nj->ij", det, b, b)
              + np.einsum("n,ni,nj->ij", det, c, c) + np.einsum("n,ni,nj->ij", det, s, s)) / 120.0
    second = second * density
    mass = density * vol
    second_c = second - mass * np.outer(com, com)  # about the centre of mass
    inertia = np.trace(second_c) * np.eye(3) - second_c
    return MassProperties(volume=float(vol), mass=float(mass), com=com, inertia=inertia)


def components(vertices, faces) -> list[tuple[np.ndarray, np.ndarray]]:
    """Connected components (faces sharing vertices), each re-indexed."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    v, f = np.asarray(vertices), np.asarray(faces)
    rows = np.repeat(f[:, 0], 2)
    cols = f[:, 1:].ravel()
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(v), len(v)))
    ncomp, label = connected_components(graph, directed=False)
    out = []
    for k in range(ncomp):
        fk = f[label[f[:, 0]] == k]
        if len(fk) < 4:
            continue
        used = np.unique(fk)
        remap = np.full(len(v), -1)
        remap[used] = np.arange(len(used))
        out.append((v[used], remap[fk]))
    return out


def _hull_volume(points) -> float:
    from scipy.spatial import ConvexHull

    try:
        return float(ConvexHull(points).volume)
    except Exception:  # flat or degenerate: no volume
        return 0.0


def _is_convex(vertices, faces) -> bool:
    hull = _hull_volume(vertices)
    if hull <= 0:
        return True
    vol = abs(float(np.einsum("ij,ij->i", vertices[faces[:, 0]],
                              np.cross(vertices[faces[:, 1]], vertices[faces[:, 2]])).sum() / 6))
    return hull <= CONVEX_RATIO * vol


def coacd_available() -> bool:
    try:
        import coacd  # noqa: F401
    except ImportError:
        return False
    return True


SHIPPED_DIR = Path(__file__).resolve().parents[3] / "scenes" / "convex"
"""Decompositions of the repository's own meshes (scenes/objects) at the default settings,
shipped so that a fresh clone does not spend minutes in CoACD (the bowl alone takes 75 s on 2
cores); read after the cache folder, never written but by `scenes/make_objects.py`."""


def _cache_dir(physics: ObjectPhysics) -> Path:
    if physics.cache_dir is not None:
        return Path(physics.cache_dir)
    root = os.environ.get("JAXZMS_CACHE")
    return Path(root) / "convex" if root else Path.home() / ".cache" / "jaxzms" / "convex"


def _coacd(vertices, faces, physics: ObjectPhysics) -> list[np.ndarray]:
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(vertices, float), np.asarray(faces, int)),
                            threshold=physics.coacd_threshold, max_convex_hull=physics.max_parts,
                            preprocess_mode="auto", seed=0)
    return [np.asarray(p[0], float) for p in parts]


def _uses_coacd(physics: ObjectPhysics) -> bool:
    return physics.decomposition == "coacd" or (physics.decomposition == "auto" and coacd_available())


def cache_name(mesh_file, physics: ObjectPhysics = ObjectPhysics()) -> str:
    """The file name of a mesh's decomposition in a cache folder: its bytes' SHA-256 and the
    settings."""
    method = physics.decomposition
    if method != "hull":
        method = "coacd" if _uses_coacd(physics) else "hull-fallback"
    settings = {"method": method,
                "threshold": physics.coacd_threshold, "max_parts": physics.max_parts, "version": 1}
    data = Path(mesh_file).read_bytes()
    return hashlib.sha256(data + json.dumps(settings, sort_keys=True).encode()).hexdigest()[:24] + ".npz"


def convex_parts(mesh_file, physics: ObjectPhysics = ObjectPhysics()) -> list[np.ndarray]:
    """Convex collision parts of a mesh: a list of (Vk, 3) vertex arrays (each used as its hull).

    Cached in `physics`' cache folder under `cache_name` (and read from `SHIPPED_DIR` when it
    holds them).
    """
    path = Path(mesh_file)
    method = physics.decomposition
    if method == "coacd" and not coacd_available():
        raise ImportError("decomposition='coacd' needs coacd: pip install 'jaxzms[coacd]'")
    use_coacd = _uses_coacd(physics)
    key = cache_name(path, physics)
    cache = _cache_dir(physics) / key
    for found in (cache, SHIPPED_DIR / key):
        if found.is_file():
            with np.load(found) as z:
                return [z[f"part_{k}"] for k in range(int(z["count"]))]
    v, f = meshes.load_mesh(path)
    if method == "hull":
        parts = [v]
    else:
        parts = []
        for cv, cf in components(v, f):
            if _is_convex(cv, cf):
                parts.append(cv)
            elif use_coacd:
                parts.extend(_coacd(cv, cf, physics))
            else:
                warnings.warn(f"{path.name}: a non-convex part collides as its convex hull "
                              "(pip install coacd for a convex decomposition)", stacklevel=2)
                parts.append(cv)
    try:
        from jaxzms.io.atomic import atomic_open

        buf = io.BytesIO()
        np.savez(buf, count=len(parts), **{f"part_{k}": p for k, p in enumerate(parts)})
        with atomic_open(cache, "wb") as fh:
            fh.write(buf.getvalue())
    except OSError as err:  # a read-only cache only costs time
        warnings.warn(f"cannot cache the convex decomposition in {cache.parent}: {err}", stacklevel=2)
    return parts


def add_object(spec: mujoco.MjSpec, name: str, mesh_file, pos, quat, *, density: float,
               physics: ObjectPhysics = ObjectPhysics()) -> MassProperties:
    """Add one mesh as a free body `name` at world pos (3,), quat (w, x, y, z).

    Its collision geoms are its convex parts (mesh assets built from vertex arrays, so no file
    path enters the model); its inertia is the mesh's own at `density`.

    Returns:
      the object's mass properties in its mesh frame.
    """
    v, f = meshes.load_mesh(mesh_file)
    props = mass_properties(v, f, density)
    body = spec.worldbody.add_body(name=name, pos=list(pos), quat=list(quat))
    body.add_freejoint(name=f"{name}_free")
    body.explicitinertial = True
    body.mass = props.mass
    body.ipos = props.com
    i = props.inertia
    body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    for k, part in enumerate(convex_parts(mesh_file, physics)):
        mesh = spec.add_mesh(name=f"{name}_part{k}")
        mesh.uservert = np.asarray(part, np.float64).ravel().tolist()
        mesh.maxhullvert = physics.max_hull_vertices
        body.add_geom(name=f"{name}_part{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"{name}_part{k}",
                      friction=[physics.friction, 0.005, 0.0001], solimp=list(physics.solimp),
                      contype=WORLD_CONTYPE,
                      conaffinity=WORLD_CONAFFINITY, group=2, mass=0.0, rgba=[0.85, 0.2, 0.2, 1])
    return props


__all__ = [
    "CONVEX_RATIO", "DEFAULT_DENSITY", "DENSITY", "MassProperties", "ObjectPhysics", "add_object",
    "SHIPPED_DIR", "cache_name", "coacd_available", "components", "convex_parts", "mass_properties"
]
