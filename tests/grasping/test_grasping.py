"""The grasping seam: grasp types and rankers by name, shared feasibility, and a toy grasp type
registered at run time seen through ranking, grasps.json, trials.csv and the viewer's labels."""

import csv
import json

import numpy as np
import pytest

from jaxzms import cli
from jaxzms.cloud import shapes
from jaxzms.grasping import GraspConfig, GraspType, Reject, rank_grasps, registry
from jaxzms.grasping.protocol import Candidates

CFG = GraspConfig(voxel_size=0.003, radius=0.012, top_k=3)
"""test_grasp.py's settings: the kernels compiled once serve both files."""


def top_down_pinch(scene, config, exhaustive=False) -> Candidates:
    """A toy grasp type: straight down onto the top of the cloud, closing along 8 directions
    about z, opened to 90 % of the stroke (the shared tests do the rest)."""
    pts = scene.cloud[scene.valid]
    top = pts[pts[:, 2] >= pts[:, 2].max() - 0.005]
    centre = np.append(top[:, :2].mean(0), pts[:, 2].max() - 0.015)
    rots = []
    for a in np.linspace(0, np.pi, 8, endpoint=False):
        x = np.array([np.cos(a), np.sin(a), 0.0])
        z = np.array([0.0, 0.0, -1.0])
        rots.append(np.stack([x, np.cross(z, x), z], axis=1))
    m = len(rots)
    zeros = np.zeros((m, 2))
    return Candidates(centre=np.repeat(centre[None], m, 0), rotation=np.array(rots),
                      width=np.full(m, 0.9 * config.gripper.stroke), score=np.linspace(1.0, 0.5, m),
                      valid=np.ones(m, bool), reason=np.zeros(m, np.int32), contact=zeros,
                      contacts=zeros.astype(int))


TOY = GraspType(name="top-down-pinch", description="toy: straight down onto the top", generate=top_down_pinch)


@pytest.fixture
def toy():
    name = registry.register(TOY)
    yield name
    registry.GRASP_TYPES.pop(name)


def test_registry_names_types_and_rankers_and_refuses_unknown_ones():
    assert {"antipodal", "rim", "pinch", "edge"} <= set(registry.GRASP_TYPES)
    assert {"locomo", "random"} <= set(registry.RANKERS) and {"verified", "refine"} <= set(registry.RERANKERS)
    with pytest.raises(ValueError, match="is a reranker: --rerank verified"):
        registry.ranker("verified")
    with pytest.raises(ValueError, match="unknown grasp type"):
        registry.grasp_type("nope")
    assert registry.grasp_type("rim").configure(CFG).voxel_size == 0.002


@pytest.mark.slow
def test_random_ranker_picks_feasible_grasps_and_reasons_are_named():
    from jaxzms.grasping import REASONS

    assert [int(r) for r in Reject] == [0, 1, 2, 3, 4, 5, 6]
    assert REASONS == ("no_pair", "tilt", "bench", "collision", "few_contacts", "unknown_space")
    box = shapes.box(20000, (0.05, 0.05, 0.08), center=(0.4, 0.0, 0.04), seed=2)
    best = rank_grasps(box, CFG, top_k=50, min_separation=0, exhaustive=True)
    rand = rank_grasps(box, CFG, top_k=5, min_separation=0, exhaustive=True, ranker="random")
    assert set(best.rejected) == set(REASONS)
    assert rand.ranker == "random" and len(rand.score) == 5
    # Every random pick is a feasible candidate; not simply LoCoMo's top five.
    assert not np.array_equal(rand.score, best.score[:5])
    assert np.all(rand.score > 0)


def test_a_toy_grasp_type_registered_at_run_time_goes_through_the_pipeline(toy, tmp_path):
    from jaxzms import io
    from jaxzms.sim import scene as scn
    from jaxzms.tasks.trials import trials_table
    from jaxzms.viewer.replay import Replay

    box = shapes.box(20000, (0.05, 0.05, 0.08), center=(0.4, 0.0, 0.04), seed=3)
    gs = rank_grasps(box, CFG, grasp_type=toy)
    assert len(gs.score) == 3 and set(gs.type) == {toy} and gs.rejected["tilt"] == 0
    # The shared tests apply to it: a pinch below the bench top is rejected by the bench test.
    low = rank_grasps(box - np.array([0, 0, 0.075]), CFG, grasp_type=toy)
    assert len(low.score) == 0 and low.rejected["bench"] == 8
    # `jaxzms grasp --list` lists it; `--type` ranks by it; grasps.json names it.
    cli.main(["grasp", "--list"])
    io.write_pcd(tmp_path / "box.pcd", box)
    cli.main(["grasp", str(tmp_path / "box.pcd"), "--type", toy, "--out", str(tmp_path / "g"),
              "--voxel-size", "0.003", "--radius", "0.012"])
    doc = json.loads((tmp_path / "g" / "grasps.json").read_text())
    assert {g["type"] for g in doc["grasps"]} == {toy}
    # Executed in physics (the trial runs any candidate): trials.csv and the replay name it.
    from jaxzms.tasks.trials import run_grasp_trials, write_trials

    sc = scn.single("cube")
    res = run_grasp_trials(sc, gs, top_k=1)
    write_trials(tmp_path / "t", res, gs, scene=sc)
    with open(tmp_path / "t" / "trials.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows[0]["type"] == toy and trials_table(res, gs)[0]["type"] == toy
    assert Replay.label(type("R", (), {"rows": rows})(), 0).startswith(toy)
