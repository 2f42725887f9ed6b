"""The `jaxzms` command line: one subcommand per job (`jaxzms --help` lists them)."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import tyro


def _console():
    from rich.console import Console

    return Console(stderr=True)


def _process(cloud: np.ndarray, voxel_size: float, radius: float, out: Path, params: dict,
             demo_index: int | None, timings: dict) -> dict:
    """Voxelise (if voxel_size > 0), compute exact ZMS, write outputs, return the summary."""
    from jaxzms import host
    from jaxzms.outputs import write_zms_outputs

    stages = {"input": int(len(cloud))}
    t0 = time.perf_counter()
    if voxel_size > 0:
        cloud = host.voxel(cloud, voxel_size)
    stages["voxel"] = int(len(cloud))
    t1 = time.perf_counter()
    report = host.zms(cloud, radius)
    t2 = time.perf_counter()
    timings.update(voxel_s=t1 - t0, zms_s=t2 - t1)
    if demo_index is not None and not 0 <= demo_index < len(cloud):
        raise SystemExit(f"--demo-index must be in [0, {len(cloud)}), got {demo_index}")
    summary = {"parameters": params, "points_after_stage": stages,
               "timings_s_first_call_includes_compile": timings}
    write_zms_outputs(out, cloud, report, summary, demo_index=demo_index)
    return {"points": len(cloud), "report": report}


def _print_result(out: Path, result: dict, timings: dict) -> None:
    from rich.table import Table

    report = result["report"]
    norm = report.norm
    table = Table(title=f"ZMS at rho = {report.radius * 1e3:g} mm")
    for col in ("points", "mean ball", "mean |n_rho| (mm)", "max |n_rho| (mm)", "max_nn", "time (s)"):
        table.add_column(col, justify="right")
    table.add_row(
        f"{result['points']:,}",
        f"{report.count.mean():.1f}" if result["points"] else "-",
        f"{norm.mean() * 1e3:.4f}" if result["points"] else "-",
        f"{norm.max(initial=0) * 1e3:.4f}",
        str(report.max_nn),
        f"{sum(timings.values()):.2f}",
    )
    console = _console()
    console.print(table)
    console.print(f"wrote {out}/: cloud.pcd zms_array.txt zm_cloud.pcd results.npz summary.json")


def demo(
    out: Path = Path("out/demo"),
    voxel_size: float = 0.001,
    radius: float = 0.008,
    seed: int = 0,
    demo_index: int | None = 7,
) -> None:
    """Generate a tabletop cloud (soda can, ball, cube), voxelise it and compute its ZMS.

    Writes cloud.pcd (with a zms_norm field), zms_array.txt, zm_cloud.pcd (cloud white, ZM points
    black), zms_demo.pcd (one point's ball), results.npz and summary.json into OUT.

    Args:
      out: output folder.
      voxel_size: voxel grid leaf, metres (0 to skip).
      radius: ZMS ball radius rho, metres.
      seed: random seed of the generated cloud.
      demo_index: point whose ball goes to zms_demo.pcd (the thesis used 7); None to skip.
    """
    from jaxzms.shapes import demo_scene

    t0 = time.perf_counter()
    cloud = demo_scene(seed=seed)
    timings = {"generate_s": time.perf_counter() - t0}
    params = {"source": "generated demo scene", "seed": seed, "voxel_size_m": voxel_size, "radius_m": radius}
    result = _process(cloud, voxel_size, radius, out, params, demo_index, timings)
    _print_result(out, result, timings)


def zms(
    cloud: Annotated[Path, tyro.conf.Positional],
    out: Path = Path("out/zms"),
    voxel_size: float = 0.0,
    radius: float = 0.008,
    demo_index: int | None = None,
) -> None:
    """Compute the ZMS of a cloud file (.pcd, .ply, .npy, .xyz), optionally voxelising first.

    Writes the same files as `demo` into OUT.

    Args:
      cloud: input point cloud file.
      out: output folder.
      voxel_size: voxel grid leaf, metres (0: use the cloud as it is).
      radius: ZMS ball radius rho, metres.
      demo_index: point whose ball goes to zms_demo.pcd; None to skip.
    """
    from jaxzms import io

    t0 = time.perf_counter()
    try:
        points = io.read_cloud(cloud)
    except (OSError, ValueError) as err:
        raise SystemExit(f"jaxzms zms: {err}") from None
    timings = {"read_s": time.perf_counter() - t0}
    params = {"source": str(cloud), "voxel_size_m": voxel_size, "radius_m": radius}
    result = _process(points, voxel_size, radius, out, params, demo_index, timings)
    _print_result(out, result, timings)


def voxel(
    cloud: Annotated[Path, tyro.conf.Positional],
    out: Path,
    voxel_size: float = 0.001,
) -> None:
    """Voxel-grid downsample a cloud file (PCL VoxelGrid semantics) and write .pcd or .ply.

    Args:
      cloud: input point cloud file (.pcd, .ply, .npy, .xyz).
      out: output file, .pcd or .ply.
      voxel_size: leaf size, metres.
    """
    from jaxzms import host, io

    try:
        points = io.read_cloud(cloud)
        down = host.voxel(points, voxel_size)
        io.write_cloud(out, down)
    except (OSError, ValueError) as err:
        raise SystemExit(f"jaxzms voxel: {err}") from None
    _console().print(f"{len(points):,} points -> {len(down):,} voxels at {voxel_size * 1e3:g} mm: {out}")


SUBCOMMANDS = {"demo": demo, "zms": zms, "voxel": voxel}


def main(args: list[str] | None = None) -> None:
    """Entry point of the `jaxzms` command."""
    tyro.extras.subcommand_cli_from_dict(
        SUBCOMMANDS,
        description="jaxzms: point clouds and Zero Moment Shift (ZMS) in JAX. Pick a subcommand.",
        args=args,
    )


if __name__ == "__main__":
    main()
