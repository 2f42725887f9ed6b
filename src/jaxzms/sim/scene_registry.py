"""Scenes by name: the one path from a name (or a mesh file, or a scan's summary.json) to a
`Scene`, for the CLI, the experiments and the sweeps.

Names: a library object (`meshes.OBJECTS`: one object at the thesis's place), "clutter"
(`clutter_objects` objects in a layout: "drop", dropped and settled in the trials' physics,
or "grid", upright and apart), or "clutter_drop" / "clutter_grid" (that layout, whatever
`layout` says). A mesh file becomes a one-object scene (`user_scene`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from jaxzms.kernels.checks import at_least, capacity
from jaxzms.sim import meshes
from jaxzms.sim import scene as scn
from jaxzms.sim import worlds as sim_worlds

LAYOUTS = sim_worlds.LAYOUTS
CLUTTER_OBJECTS = 15
"""Objects in a named clutter scene."""


def scene_label(name: str, layout: str = "drop") -> str:
    """A scene name with its clutter layout made explicit: 'clutter' -> 'clutter_drop' or
    'clutter_grid'; any other name unchanged (sweeps key their groups by it)."""
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    return f"clutter_{layout}" if name == "clutter" else name


def scene_names() -> list[str]:
    """Every name `named_scene` knows: the library objects, 'clutter', 'clutter_drop', 'clutter_grid'."""
    return sorted(meshes.OBJECTS) + ["clutter"] + [f"clutter_{k}" for k in LAYOUTS]


def clutter(n: int, seeds, layout: str = "drop", *, names=None, config=None) -> list[scn.Scene]:
    """Clutter worlds of every seed: 'drop' (settled, `worlds.drop_clutters`, batched) or
    'grid' (`scene.clutter`: upright, apart); `names`: the objects drawn from (default all)."""
    config = config or sim_worlds.SettleConfig()
    if layout == "drop":
        return sim_worlds.drop_clutters(n, seeds, names=names, config=config)
    if layout == "grid":
        return [scn.clutter(n, s, names=names) for s in seeds]
    raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")


def named_scene(name: str, *, seed: int = 0, layout: str = "drop",
                clutter_objects: int = CLUTTER_OBJECTS) -> scn.Scene:
    """A scene by name (see the module docstring)."""
    return named_scenes(name, worlds=1, seed=seed, layout=layout, clutter_objects=clutter_objects)[0]


def named_scenes(name: str, *, worlds: int = 1, seed: int = 0, layout: str = "drop",
                 clutter_objects: int = CLUTTER_OBJECTS) -> list[scn.Scene]:
    """`worlds` scenes of a name: clutter from seeds seed, seed + 1, ... (settled in one batch);
    an object scene repeated."""
    label = scene_label(name, layout)
    if label.startswith("clutter_") and label[len("clutter_"):] in LAYOUTS:
        return clutter(clutter_objects, range(seed, seed + worlds), label[len("clutter_"):])
    if name not in meshes.OBJECTS:
        raise ValueError(f"unknown scene {name!r}; choose from {scene_names()}")
    return [scn.single(name)] * worlds


def user_scene(path, *, scale: float = 1.0, name: str | None = None) -> scn.Scene:
    """One user mesh (.obj, .stl, .ply; metres times `scale`) at the single object's place."""
    at_least("object scale", scale, strict=True)
    path = Path(path)
    return scn.single(name or path.stem, mesh_file=scn.user_object(path, scale=scale))


@dataclasses.dataclass(frozen=True)
class SceneChoice:
    """Which scene a command scans (the CLI's scene options; one meaning in every command).

    Attributes:
      scene: an object name (soda_can, bowl, cube, two_cubes, mug, door_handle, gear, disk,
        drill) for one object at world (0.4, 0, 1), or "clutter" for --clutter-objects objects.
      object: a mesh file (.obj, .stl, .ply, metres) to scan instead of a named object.
      object_scale: scale applied to --object (0.001 for a mesh in millimetres).
      layout: clutter only: "drop" drops the objects in random orientations and simulates them
        (MuJoCo) until at rest, piles and leaning objects included (summary.json's "settle"
        says how they came to rest); "grid" stands them upright and apart ("pile" and
        "packed": `jaxzms clear --objects` only).
      clutter_objects: objects per clutter world.
      pose: one object "drop"ped from a seeded random orientation and settled, "settle"d from
        its file's orientation, or "as-is"; auto: drop for --object, as-is for library objects.
    """

    scene: str = "soda_can"
    object: Path | None = None
    object_scale: float = 1.0
    layout: Literal["drop", "grid", "pile", "packed"] = "drop"
    clutter_objects: int = CLUTTER_OBJECTS
    pose: Literal["auto", "drop", "settle", "as-is"] = "auto"

    def scenes(self, worlds: int = 1, seed: int = 0) -> list[scn.Scene]:
        """`worlds` scenes (clutter: seeds seed, seed + 1, ...), checked (errors name flags)."""
        return cli_scenes(self.scene, self.object, self.object_scale, worlds, seed, self.layout,
                          self.clutter_objects, self.pose)

    def parameters(self) -> dict:
        """What a scan's summary.json records of the choice."""
        out = {"object": None if self.object is None else str(Path(self.object).resolve()),
               "object_scale": self.object_scale}
        if self.scene == "clutter" and self.object is None:
            out.update(layout=self.layout, clutter_objects=self.clutter_objects)
        return out


def resting_scene(name: str | None = None, *, mesh_file=None, scale: float = 1.0, pose: str = "auto",
                  seed: int = 0) -> scn.Scene:
    """One object (a library name, or a user mesh) at the thesis's place, at rest as `pose` says
    (`rest.resting_object`: auto = drop for a mesh, as-is for a library object)."""
    from jaxzms.sim import rest  # rest imports worlds: imported here, as layouts is below

    return rest.resting_object(name, mesh_file=mesh_file, scale=scale, pose=pose, seed=seed)


def user_bench(meshes, layout: str, seed: int = 0, *, scale: float = 1.0, config=None) -> scn.Scene:
    """A bench of the user's meshes, each once, in `layout` (`layouts.benchmark_scene`: 'pile',
    'packed', 'drop' or 'grid'): labels are the file stems, numbered where a stem repeats."""
    from jaxzms.sim import layouts

    files: dict = {}
    for path in meshes:
        label, k = Path(path).stem, 1
        while label in files:
            label, k = f"{Path(path).stem}_{k}", k + 1
        files[label] = scn.user_object(path, scale=scale)
    if not files:
        raise ValueError("no meshes to clear")
    return layouts.benchmark_scene(layout, files, seed, config=config or sim_worlds.SettleConfig())


def cli_scenes(scene: str, object: Path | None = None, object_scale: float = 1.0, worlds: int = 1,
               seed: int = 0, layout: str = "drop", clutter_objects: int = CLUTTER_OBJECTS,
               pose: str = "auto") -> list[scn.Scene]:
    """The scenes of the CLI's --scene / --object / --worlds / --seed / --layout /
    --clutter-objects / --pose, checked (errors name the flags). A single object rests as
    `pose` says (`rest.resting_object`: auto = drop for --object, as-is for library objects)."""
    capacity("--worlds", worlds)
    capacity("--clutter-objects", clutter_objects)
    at_least("--object-scale", object_scale, strict=True)
    at_least("--seed", seed)
    if scene == "clutter" and object is None:
        return named_scenes(scene, worlds=worlds, seed=seed, layout=layout, clutter_objects=clutter_objects)
    if pose == "as-is" or (pose == "auto" and object is None):
        if object is not None:
            return [user_scene(object, scale=object_scale)] * worlds
        return named_scenes(scene, worlds=worlds, seed=seed, layout=layout, clutter_objects=clutter_objects)
    return [resting_scene(scene, mesh_file=object, scale=object_scale, pose=pose, seed=s)
            for s in range(seed, seed + worlds)]


def scene_of_scan(summary: dict) -> scn.Scene:
    """The scene a `jaxzms scan` summary.json describes (its objects in the 6-DoF poses they
    were scanned in, settled clutter included): library meshes by name, a user mesh from the
    scan's `object` / `object_scale` parameters."""
    objects, params = summary.get("objects"), summary.get("parameters", {})
    if not objects:
        raise ValueError("this scan's summary.json lists no objects (is it a `jaxzms scan` folder? "
                         "`jaxzms cloud` captures have no ground-truth scene to grasp in)")
    mesh = None
    if params.get("object"):
        mesh = scn.user_object(params["object"], scale=float(params.get("object_scale", 1.0)))
    placed = []
    for o in objects:
        path = mesh if mesh is not None else scn.object_dir() / f"{o['name']}.obj"
        if not Path(path).is_file():
            raise ValueError(f"object {o['name']!r} of the scan: no mesh {path}")
        placed.append(scn.PlacedObject.from_json(o, Path(path)))
    return scn.Scene(summary["scene"], tuple(placed))


__all__ = [
    "CLUTTER_OBJECTS", "LAYOUTS", "SceneChoice", "cli_scenes", "clutter", "named_scene", "named_scenes",
    "resting_scene", "scene_label", "scene_names", "scene_of_scan", "user_bench", "user_scene"
]
