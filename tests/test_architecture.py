"""The layout's rules, read from the source (ast): layers, private names, function length, and
the CLI's defaults being the config classes' own."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re
from pathlib import Path

import pytest

import jaxzms

SRC = Path(jaxzms.__file__).parent
ROOT = SRC.parent.parent
MAX_FUNCTION_LINES = 80

LAYERS = {
    "kernels": 0, "common": 0,
    "io": 1,
    "cloud": 2,
    "sim": 3,
    "grasping": 4,
    "tasks": 5, "sweeps": 5, "viewer": 5,
    "cli": 6,
}
"""Each folder of jaxzms (and the CLI) and its layer: a module imports only its own
layer or lower ones (the package's __init__ re-exports, so it is exempt)."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _sources(*folders: Path):
    for folder in folders:
        yield from sorted(p for p in folder.rglob("*.py") if ".venv" not in p.parts)


def _imports(tree: ast.AST, module: str):
    """(imported module, imported names, line) of every import in a module, lazy ones too."""
    package = module if module.count(".") == 0 else module.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + [base]).strip(".")
            yield base, [a.name for a in node.names], node.lineno


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in _sources(SRC)}
    graph = {}
    for name, path in modules.items():
        deps = set()
        for target, names, _ in _imports(ast.parse(path.read_text()), name):
            for candidate in [target] + [f"{target}.{n}" for n in names]:
                if candidate in modules and candidate != name:
                    deps.add(candidate)
        graph[name] = deps
    return graph


def test_no_import_cycle_between_modules():
    graph = _graph()
    state: dict[str, int] = {}

    def visit(node, trail):
        state[node] = 1
        for dep in graph[node]:
            if state.get(dep) == 1:
                cycle = trail[trail.index(dep):] + [dep] if dep in trail else [node, dep]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep, trail + [dep])
        state[node] = 2

    for node in graph:
        if node not in state:
            visit(node, [node])


def test_imports_point_down_the_layers():
    def layer(module: str) -> int | None:
        parts = module.split(".")
        return LAYERS.get(parts[1]) if len(parts) > 1 else None

    wrong = []
    for module, deps in _graph().items():
        if module == "jaxzms" or layer(module) is None:
            continue
        assert layer(module) is not None, f"{module} has no layer in LAYERS"
        for dep in deps:
            if dep != "jaxzms" and layer(dep) is not None and layer(dep) > layer(module):
                wrong.append(f"{module} (layer {layer(module)}) imports {dep} (layer {layer(dep)})")
            if module.startswith("jaxzms.kernels") and not dep.startswith("jaxzms.kernels"):
                wrong.append(f"{module} imports {dep}: kernels import only kernels")
    assert not wrong, "\n".join(wrong)
    top = {p.stem if p.is_file() else p.name for p in SRC.iterdir()
           if (p.suffix == ".py" and p.stem != "__init__") or (p.is_dir() and (p / "__init__.py").exists())}
    assert top == set(LAYERS), f"modules without a layer: {top - set(LAYERS)}; stale: {set(LAYERS) - top}"


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


@pytest.mark.parametrize("folder", ["src", "experiments", "scenes"])
def test_no_private_name_is_used_from_another_module(folder):
    """A leading underscore means private: no module imports one, from jaxzms or its modules,
    nor reads one as an attribute of a jaxzms module."""
    wrong = []
    for path in _sources(ROOT / folder):
        tree = ast.parse(path.read_text())
        where = path.relative_to(ROOT)
        aliases = set()
        for target, names, line in _imports(tree, _module_name(path) if folder == "src" else path.stem):
            if not target.startswith("jaxzms"):
                continue
            if any(_private(part) for part in target.split(".")):
                wrong.append(f"{where}:{line} imports private module {target}")
            wrong += [f"{where}:{line} imports private {target}.{n}" for n in names if _private(n)]
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("jaxzms"):
                aliases |= {a.asname or a.name for a in node.names}
            elif isinstance(node, ast.Import):
                aliases |= {a.asname or a.name.split(".")[0] for a in node.names
                            if a.name.startswith("jaxzms")}
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and _private(node.attr) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases):
                wrong.append(f"{where}:{node.lineno} reads {node.value.id}.{node.attr}")
    assert not wrong, "\n".join(wrong)


def test_no_function_is_longer_than_the_limit():
    long = []
    for path in _sources(SRC):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}: {lines} lines")
    assert not long, "\n".join(long)


def _fields(cls) -> dict:
    return {f.name: f.default for f in dataclasses.fields(cls)}


def test_cli_defaults_are_the_config_classes_defaults():
    """Every subcommand option that is a config class takes that class's own default, and
    what tyro parses from an empty command line equals the class's defaults field by field."""
    import tyro

    from jaxzms import cli
    from jaxzms.cloud.pipeline import CloudConfig, ZmsConfig
    from jaxzms.grasping import GraspConfig

    seen = set()
    for name, fn in cli.SUBCOMMANDS.items():
        for param in inspect.signature(fn).parameters.values():
            cls = inspect.get_annotations(fn, eval_str=True).get(param.name)
            if cls in (CloudConfig, ZmsConfig, GraspConfig):
                seen.add(cls)
                assert param.default == cls(), f"{name} --{param.name}: default differs from {cls.__name__}()"
    assert seen == {CloudConfig, ZmsConfig, GraspConfig}

    for cls in (CloudConfig, ZmsConfig, GraspConfig):
        parsed = tyro.cli(cls, args=[], config=(tyro.conf.OmitArgPrefixes,))
        assert _fields(parsed) == _fields(cls), cls.__name__
    parsed = tyro.cli(GraspConfig, args=["--gripper", "2f140", "--friction-cone", "0.5", "--top-k", "3"],
                      config=(tyro.conf.OmitArgPrefixes,))
    assert parsed.gripper.name == "robotiq-2f140" and parsed.friction == 0.5 and parsed.top_k == 3


def test_trial_defaults_follow_the_grasp_and_gripper_configs():
    from jaxzms import cli
    from jaxzms.grasping import GraspConfig
    from jaxzms.sim.gripper_physics import GripperPhysics

    params = inspect.signature(cli.trial).parameters
    assert params["top_k"].default == GraspConfig().top_k
    assert params["gripper"].default == GraspConfig().gripper
    assert params["grip_force"].default == GripperPhysics().grip_force
    assert params["pad_friction"].default == GripperPhysics().pad_friction
    assert params["voxel_size"].default == GraspConfig().voxel_size and params["radius"].default == 0.016


def test_sweep_defaults_follow_the_cloud_config():
    from jaxzms import cli
    from jaxzms.cloud.pipeline import CloudConfig

    params = inspect.signature(cli.SUBCOMMANDS["sweep"]).parameters
    assert params["near"].default == (CloudConfig().depth_min,)
    assert params["noise_px"].default == (CloudConfig().noise_px,)


MAX_MODULE_LINES = 500
"""Every module of jaxzms, the CLI's included: one concern a module."""
MAX_CLI_LINES = 650
CLI_MODULES = tuple(sorted(str(p.relative_to(SRC)) for p in (SRC / "cli").glob("*.py")))
"""The command line's modules (parsing and printing only): every job is in the library."""


def test_no_module_is_longer_than_the_cap():
    long = [f"{p.relative_to(ROOT)}: {n} lines" for p in _sources(SRC)
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES]
    assert not long, "\n".join(long)


def test_the_cli_only_parses_and_prints():
    """Under MAX_CLI_LINES in all, and no computation: no NumPy, no jax.numpy, no kernels but
    the argument checks (the jobs are library functions: `jaxzms.tasks.jobs` and the rest)."""
    paths = [SRC / m for m in CLI_MODULES]
    assert sum(len(p.read_text().splitlines()) for p in paths) < MAX_CLI_LINES
    wrong = []
    for path in paths:
        for target, _, line in _imports(ast.parse(path.read_text()), "jaxzms.cli"):
            computes = target.split(".")[0] in ("numpy", "scipy") or target.startswith("jax.numpy")
            if computes or (target.startswith("jaxzms.kernels") and target != "jaxzms.kernels.checks"):
                wrong.append(f"{path.name}:{line} imports {target}")
    assert not wrong, "\n".join(wrong)


ROTATION_NAME = re.compile(r"(^|_)(quat|rpy|slerp)(_|$)|axis_angle")
ROTATION_CALLS = ("mju_mat2Quat", "mju_quat2Mat", "mju_axisAngle2Quat", "mju_euler2Quat", "mju_mulQuat")


def test_rotation_conversions_live_in_one_module():
    wrong = []
    for folder in ("src", "experiments", "scenes"):
        for path in _sources(ROOT / folder):
            if path == SRC / "common" / "rotations.py":
                continue
            tree = ast.parse(path.read_text())
            for node in ast.walk(tree):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and ROTATION_NAME.search(
                        node.name):
                    wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} defines {node.name}")
                if isinstance(node, ast.Attribute) and node.attr in ROTATION_CALLS:
                    wrong.append(f"{path.relative_to(ROOT)}:{node.lineno} calls {node.attr}")
            for target, _, line in _imports(tree, path.stem):
                if target.startswith("scipy.spatial.transform"):
                    wrong.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert not wrong, "\n".join(wrong)


SCENE_MAKERS = {"single", "clutter", "drop_clutter", "drop_clutters", "drop_clutters_mjx", "user_object",
                "named", "named_scene", "clutter_scenes", "resting_object", "rest_single", "benchmark_scene",
                "pile_scene", "packed_scene"}
SCENE_MODULES = ("jaxzms.sim.scene", "jaxzms.sim.worlds", "jaxzms.sim.settle_mjx", "jaxzms.sim.rest")
SCENE_HOMES = ("src/jaxzms/sim/scene.py", "src/jaxzms/sim/worlds.py", "src/jaxzms/sim/scene_registry.py",
               "src/jaxzms/sim/layouts.py", "src/jaxzms/sim/settle_mjx.py", "src/jaxzms/sim/rest.py")
SCENE_EXEMPT = {"experiments/bench_worlds.py": "times the settling functions themselves"}


def test_the_scene_registry_is_the_only_path_to_a_scene():
    """Outside the scene modules, src, experiments and scenes/ get scenes from
    `jaxzms.sim.scene_registry`, never from scene.single / clutter / worlds.drop_clutter ..."""
    wrong = []
    for folder in ("src", "experiments", "scenes"):
        for path in _sources(ROOT / folder):
            where = str(path.relative_to(ROOT))
            if where in SCENE_HOMES or where in SCENE_EXEMPT:
                continue
            tree = ast.parse(path.read_text())
            aliases = set()
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.module == "jaxzms.sim":
                    aliases |= {a.asname or a.name for a in node.names
                                if a.name in ("scene", "worlds", "settle_mjx", "rest")}
                elif isinstance(node, ast.ImportFrom) and node.module in SCENE_MODULES:
                    wrong += [f"{where}:{node.lineno} imports {a.name}" for a in node.names
                              if a.name in SCENE_MAKERS]
            for node in ast.walk(tree):
                f = node.func if isinstance(node, ast.Call) else None
                if (isinstance(f, ast.Attribute) and f.attr in SCENE_MAKERS and isinstance(f.value, ast.Name)
                        and f.value.id in aliases):
                    wrong.append(f"{where}:{node.lineno} calls {f.value.id}.{f.attr}")
    assert not wrong, "\n".join(wrong)


def test_every_module_the_readme_names_is_reachable_after_import_jaxzms():
    """A fresh interpreter: `import jaxzms` alone, then dotted access to each layer and kernel
    module (imported lazily), and the package ships py.typed."""
    import subprocess
    import sys

    code = ("import jaxzms, importlib.resources as r; jaxzms.kernels.locomo.rank_scene; jaxzms.kernels.tsdf; "
            "jaxzms.kernels.view_align; jaxzms.cloud.pipeline; jaxzms.grasping.planner; jaxzms.io.pcd; "
            "assert r.files('jaxzms').joinpath('py.typed').is_file(); print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "ok", out.stderr[-2000:]
