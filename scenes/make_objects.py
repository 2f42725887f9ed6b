"""Write the generated object meshes (OBJ, metres, resting on z = 0) into scenes/objects/, and
the workcell MJCF of each single-object scene and of the default clutter into scenes/.

Open one in MuJoCo's viewer: python -m mujoco.viewer --mjcf scenes/soda_can.xml

Usage:
  python scenes/make_objects.py
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from jaxzms.sim import meshes, scene_registry  # noqa: E402

if __name__ == "__main__":
    out = Path(__file__).parent / "objects"
    for name, make in meshes.OBJECTS.items():
        path = meshes.write_obj(out / f"{name}.obj", make())
        v, f = make()
        print(f"{path}: {len(v)} vertices, {len(f)} triangles")
    for name in list(meshes.OBJECTS) + ["clutter"]:
        print(scene_registry.named_scene(name, layout="grid").save(Path(__file__).parent / f"{name}.xml"))
