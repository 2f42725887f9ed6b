"""Write the generated object meshes (OBJ, metres, resting on z = 0) into scenes/objects/, their
convex decompositions at the default physics into scenes/convex/ (shipped: CoACD takes minutes
on a fresh clone), and the workcell MJCF of each single-object scene and of the default clutter
into scenes/.

Open one in MuJoCo's viewer: python -m mujoco.viewer --mjcf scenes/soda_can.xml

Usage:
  python scenes/make_objects.py
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
from jaxzms.sim import meshes, physics_objects, scene_registry  # noqa: E402

if __name__ == "__main__":
    out = Path(__file__).parent / "objects"
    for name, make in meshes.OBJECTS.items():
        path = meshes.write_obj(out / f"{name}.obj", make())
        v, f = make()
        print(f"{path}: {len(v)} vertices, {len(f)} triangles")
        parts = physics_objects.convex_parts(path)  # the user's cache, else computed
        shipped = physics_objects.SHIPPED_DIR / physics_objects.cache_name(path)
        shipped.parent.mkdir(parents=True, exist_ok=True)
        np.savez(shipped, count=len(parts), **{f"part_{k}": p for k, p in enumerate(parts)})
        print(f"  {len(parts)} convex parts: {shipped}")
    for name in list(meshes.OBJECTS) + ["clutter"]:
        print(scene_registry.named_scene(name, layout="grid").save(Path(__file__).parent / f"{name}.xml"))
