"""The one planner: its chain of types, retries and fallbacks, passing over failed grasps, the
rerankers, the same outputs as before it existed (ae4509b's grasps, trials and sweep rows on
fixed seeds), and a reranker registered at run time followed through every grasping command."""

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest

from jaxzms import cli
from jaxzms.cloud import shapes
from jaxzms.grasping import GraspConfig, rank_grasps, registry
from jaxzms.grasping.planner import PlanContext, PlannerConfig, chain, plan
from jaxzms.grasping.protocol import Reranker, take

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "golden_planner.json"
"""Pinned outputs: `rank_grasps` of every type and ranker, `plan` (locomo, random, verified), a
trial and a trial-sweep row on the soda can, pinch and edge on the gear, and a box too thin for
antipodal pairs (rank_grasps: none; plan: FINE, then pinch). First made by the code before the
planner (commit ae4509b, its `tests/data/make_golden_ae4509b.py`), and the planner equalled them;
remade from the code itself where a change of the method was meant (`JAXZMS_REGEN_GOLDEN=1`
writes them: say in the commit what moved): 2026-12-24, LoCoMo's anchors drawn only where a
normal can pair (`locomo.pairable`) and the pinch scored from its part's centroid (the can's
antipodal feasible counts, the random baseline's and the rim's picks, the gear's and the thin
box's pinch scores moved; LoCoMo's top 5 on the can did not)."""

CFG = GraspConfig(voxel_size=0.003, radius=0.012, top_k=3)
"""test_grasp.py's settings: the kernels compiled once serve both files."""


def _gset(g) -> dict:
    return {"position": np.round(g.position, 6).tolist(), "width": np.round(g.width, 6).tolist(),
            "score": np.round(g.score, 6).tolist(), "type": [str(t) for t in g.type],
            "feasible": int(g.feasible), "candidates": int(g.candidates), "ranker": g.ranker}


def test_the_chain_is_the_listed_types_then_their_declared_retries_and_fallbacks():
    assert [s.label for s in chain(PlannerConfig())] == ["antipodal", "antipodal:fine", "pinch", "pinch:low",
                                                         "pinch:thin"]
    clear = PlannerConfig.for_command("clear")
    assert [s.label for s in chain(clear)] == list(clear.types)  # as before the planner
    assert [s.label for s in chain(dataclasses.replace(clear, fallbacks=True))] == [
        "antipodal", "rim", "pinch", "edge", "antipodal:fine", "pinch:low", "pinch:thin"]
    for command in ("grasp", "trial-sweep"):  # one type, as rank_grasps ranked it
        assert [s.label for s in chain(PlannerConfig.for_command(command))] == ["antipodal"]
    assert chain(PlannerConfig())[1].overrides["voxel_size"] == 0.002
    for bad in ({"types": ()}, {"types": ("nope",)}, {"ranker": "nope"}, {"rerank": ("nope",)}):
        with pytest.raises(ValueError):
            PlannerConfig(**bad)


def test_outputs_equal_the_pinned_ones():
    """Grasps, trials and a trial-sweep row equal the pinned ones (`GOLDEN`) on the same seeds (the
    verified set's `ranker` was 'verified' at ae4509b; verification is a reranker now: ranker
    locomo, rerank verified)."""
    from jaxzms.cloud.pipeline import CloudConfig
    from jaxzms.grasping.rerankers.verified import VerifyConfig
    from jaxzms.sim import scan as sim_scan
    from jaxzms.sim import scene_registry
    from jaxzms.sim.execution import TrialConfig, build
    from jaxzms.sweeps import outcome
    from jaxzms.tasks.trials import run_grasp_trials

    want = json.loads(GOLDEN.read_text()) if GOLDEN.is_file() else {}
    got = {}
    sc = scene_registry.named_scene("soda_can")
    views, cloud = sim_scan.scan_cloud(sc)
    cfg = GraspConfig(top_k=5)
    for t in ("antipodal", "rim", "pinch"):
        for r in ("locomo", "random"):
            got[f"rank/{t}/{r}"] = _gset(rank_grasps(cloud, cfg, grasp_type=t, ranker=r))
    for r in ("locomo", "random"):
        g, _ = plan(cloud, cfg, PlannerConfig(ranker=r), views=views, cloud_config=CloudConfig(),
                    context=PlanContext(seed=3))
        got[f"plan/{r}"] = _gset(g)
    res = run_grasp_trials(sc, g, TrialConfig(), top_k=2)
    got["trial/random"] = {"success": res.success.tolist(), "failure": [str(f) for f in res.failure],
                           "lift": np.round(res.lift_height_m, 4).tolist()}
    group = outcome.TrialGroup("soda_can", 0.004, 0.016)
    row = outcome.run_trial_group(group, sc, cloud, build(sc, TrialConfig()), TrialConfig(), top_k=2,
                                  trials_per_grasp=1, seed=0)
    got["trial_sweep"] = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in row.items()
                          if not k.endswith("_s")}
    g, info = plan(cloud, cfg, PlannerConfig(rerank=("verified",)), views=views, cloud_config=CloudConfig(),
                   context=PlanContext(seed=1, settings={"verified": VerifyConfig(candidates=4, trials=1,
                                                                                  seed=1)}))
    got["plan/verified"] = {**_gset(g), "ranker": "verified", "predicted": info["predicted_success"]}
    assert g.ranker == "locomo" and info["rerank"] == ["verified"]
    gear = np.asarray(sim_scan.scan_cloud(scene_registry.named_scene("gear"))[1])
    got["rank/gear/pinch"] = _gset(rank_grasps(gear, cfg, grasp_type="pinch"))
    got["rank/gear/edge"] = _gset(rank_grasps(gear, cfg, grasp_type="edge"))
    # A box too thin for antipodal pairs at a coarse leaf: grasp and trial-sweep's planner finds
    # none, as rank_grasps did; trial's falls back to the finer leaf, then to pinches, as
    # plan_grasps did.
    box = shapes.box(8000, (0.05, 0.03, 0.012), center=(0.4, 0.0, 0.006), seed=3)
    coarse = GraspConfig(voxel_size=0.006, radius=0.024, top_k=3)
    got["fallback/rank"] = _gset(plan(box, coarse, PlannerConfig.for_command("grasp"))[0])
    swept, _ = plan(box, coarse, PlannerConfig.for_command("trial-sweep"))
    assert _gset(swept) == got["fallback/rank"]
    g, info = plan(box, coarse, PlannerConfig(ranker="locomo"))
    got["fallback/plan"] = {**_gset(g), "fine": "antipodal:fine" in info["tried"],
                            "pinch": info["stage"] == "pinch"}
    if os.environ.get("JAXZMS_REGEN_GOLDEN") == "1":
        GOLDEN.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
        want = got
    assert set(got) == set(want)
    for key in want:
        assert got[key] == want[key], key


CALLS: list = []


def _reverse(grasps, scene, config):
    """A toy reranker: the ranked set reversed; it records that it ran and what it saw."""
    CALLS.append((len(grasps.score), len(scene.cloud), scene.context.seed))
    return take(grasps, np.arange(len(grasps.score))[::-1]), {"toy_reversed": len(grasps.score)}


TOY = Reranker(name="toy-reverse", description="toy: the ranked set reversed", rerank=_reverse,
               candidates=lambda context: 4)


@pytest.fixture
def toy():
    name = registry.register(TOY)
    CALLS.clear()
    yield name
    registry.RERANKERS.pop(name)


def test_a_reranker_registered_at_run_time_reaches_the_planner_and_every_command(toy, tmp_path, monkeypatch):
    from jaxzms import io
    from jaxzms.sweeps import outcome
    from jaxzms.tasks import jobs

    box = shapes.box(20000, (0.05, 0.05, 0.08), center=(0.4, 0.0, 0.04), seed=3)
    plain, _ = plan(box, CFG, PlannerConfig())
    turned, info = plan(box, CFG, PlannerConfig(rerank=(toy,)))
    assert CALLS and CALLS[-1][0] == 4  # it asked to see 4 and was given 4 (top_k is 3)
    assert info["toy_reversed"] == 4 and len(turned.score) == 3
    assert turned.score[0] <= plain.score[-1]  # the worst of the four is first now
    # `jaxzms grasp --rerank toy-reverse` writes the toy's order and names it.
    io.write_pcd(tmp_path / "box.pcd", box)
    cli.main(["grasp", str(tmp_path / "box.pcd"), "--rerank", toy, "--out", str(tmp_path / "g"),
              "--voxel-size", "0.003", "--radius", "0.012", "--top-k", "3"])
    doc = json.loads((tmp_path / "g" / "grasps.json").read_text())
    assert doc["plan"]["rerank"] == [toy] and doc["plan"]["toy_reversed"] == 4
    assert np.allclose([g["score"] for g in doc["grasps"]], turned.score, atol=1e-6)
    # trial, trial-sweep and clear hand the same planner to their jobs.
    seen = {}

    class Stop(Exception):
        pass

    def catch(name):
        def job(*args, **kwargs):
            seen[name] = kwargs.get("planner") or kwargs["config"].planner
            raise Stop
        return job

    monkeypatch.setattr(jobs, "scene_and_cloud", lambda *a, **k: (None, box, "box", None))
    monkeypatch.setattr(jobs, "trial_folder", catch("trial"))
    monkeypatch.setattr(jobs, "clear_folder", lambda out, sc, config: catch("clear")(config=config))
    monkeypatch.setattr(outcome, "sweep_trials", catch("trial-sweep"))
    for command in ("trial", "trial-sweep", "clear"):
        with pytest.raises(Stop):
            cli.main([command, "--rerank", toy, "--type", "rim", "--ranker", "random", "--no-fallbacks"])
        p = seen[command]
        assert (p.types, p.ranker, p.rerank, p.fallbacks) == (("rim",), "random", (toy,), False), command


def test_a_pool_goes_on_down_the_chain_and_keeps_each_entrys_grasps_in_order():
    """`PlannerConfig.pool`: with a pool no entry fills alone, every entry is tried and the set
    is each entry's own ranking (`rank_grasps` at that entry's settings) one after the other,
    counts added up; a pool the first entry fills stops there, as pool 1 does (the arm test
    off: `rank_grasps` here has none)."""
    from jaxzms.grasping.protocol import concat

    box = shapes.box(8000, (0.05, 0.025, 0.02), center=(0.4, 0.0, 0.01), seed=3)
    cfg = GraspConfig(voxel_size=0.003, radius=0.012, top_k=50)
    steps = chain(PlannerConfig())
    own = [rank_grasps(box, dataclasses.replace(cfg, **s.overrides), grasp_type=s.type) for s in steps]
    gave = [s.label for s, g in zip(steps, own) if len(g.score)]
    assert len(gave) >= 2  # the case needs two entries with grasps
    big = sum(len(g.score) for g in own) + 1
    g, info = plan(box, cfg, PlannerConfig(pool=big, arm=False))
    assert info["tried"] == [s.label for s in steps] and info["stage"] == "+".join(gave)
    want = concat(*[o for o in own if len(o.score)])
    n = min(cfg.top_k, len(want.score))  # the plan returns the first top_k of the pool
    want = take(want, np.arange(n))
    assert len(g.score) == n and list(g.type) == list(want.type)
    assert np.allclose(g.position, want.position) and np.allclose(g.width, want.width)
    assert g.feasible == sum(o.feasible for o in own if len(o.score))
    assert g.rejected == {k: sum(o.rejected[k] for o in own if len(o.score)) for k in want.rejected}
    first, _ = plan(box, cfg, PlannerConfig(arm=False))
    filled, info1 = plan(box, cfg, PlannerConfig(arm=False, pool=len(own[steps.index(
        next(s for s, o in zip(steps, own) if len(o.score)))].score)))
    assert info1["stage"] == gave[0] and np.allclose(filled.position, first.position)
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError, match="pool"):
            PlannerConfig(pool=bad)


def test_the_arm_test_keeps_grasps_the_ur5_executes_and_rejects_those_beyond_its_reach():
    """A box in front of the base: every planned grasp carries joints whose forward kinematics
    put the grasp centre on it at the grasp and lift_height above it at the lift (an independent
    check: `kinematics.forward`); the same box 1.1 m out has grasps only without the arm test,
    and with it each is rejected as `reach`."""
    from jaxzms.sim import kinematics
    from jaxzms.sim.execution import TrialConfig

    trial = TrialConfig()
    for x, reachable in ((0.45, True), (1.1, False)):
        box = shapes.box(8000, (0.05, 0.025, 0.04), center=(x, 0.0, 0.02), seed=3)
        free, _ = plan(box, CFG, PlannerConfig(arm=False))
        armed, _ = plan(box, CFG, PlannerConfig())  # out of reach, every entry of the chain tried
        assert len(free.score) and free.joints is None
        if not reachable:
            assert len(armed.score) == 0 and armed.rejected["reach"] >= len(free.score)
            continue
        assert len(armed.score) and armed.joints.shape == (len(armed.score), 3, 6)
        tool = kinematics.forward(armed.joints)  # (K, 3, 4, 4)
        centre = tool[..., :3, 3] + kinematics.FLANGE_TO_GRASP * tool[..., :3, 2]
        assert np.allclose(centre[:, 1], armed.position, atol=1e-6)
        assert np.allclose(centre[:, 2], armed.position + [0, 0, trial.lift_height], atol=1e-6)
        assert np.allclose(centre[:, 0], armed.position - trial.pregrasp_distance * armed.rotation[:, :, 2],
                           atol=1e-6)
        assert np.allclose(tool[:, 1, :3, 2], armed.rotation[:, :, 2], atol=1e-6)
        row = armed.pose_columns(0)
        assert np.allclose([float(v) for v in row["joints_grasp_rad"].split()], armed.joints[0, 1], atol=1e-6)
        assert np.allclose([float(v) for v in row["quat_xyzw"].split()], armed.quaternion_xyzw[0], atol=1e-6)
