"""The `pinch` grasp type (grasping/candidates/pinch.py): top-down fingertip pinches from the
footprint alone. Known answers on analytic bars: across the short side, as wide as the bar, the
tips at bench + tip_clearance; none on a plate wider than the stroke both ways; held in physics;
and the planner falls back to it where the antipodal pairs find nothing (the antipodal type
declares it)."""

import dataclasses

import numpy as np
import pytest

from jaxzms import grasping as grasp
from jaxzms.cloud import shapes
from jaxzms.sim import execution as tr
from jaxzms.sim import meshes
from jaxzms.sim import scene as scn
from oracles import lowest_finger_point

BAR = (0.012, 0.07, 0.012)
"""A 12 mm square bar lying along y: lower than the pads, its sides too short for normals."""
CENTRE = (0.4, 0.0)
TIP_TOL = 2e-4


def _seen(size, rng, side=True) -> np.ndarray:
    """A box's top (and, with `side`, its -x side), as one oblique view sees a bar on the bench."""
    pts = shapes.box(8000, size, center=(*CENTRE, size[2] / 2), seed=rng)
    top = pts[:, 2] > size[2] - 1e-5
    left = np.abs(pts[:, 0] - (CENTRE[0] - size[0] / 2)) < 1e-5
    return pts[top | (left & side)]


def test_pinch_closes_across_the_bar_as_wide_as_it_with_the_tips_off_the_bench(rng):
    cfg = dataclasses.replace(grasp.GraspConfig(), top_k=5, voxel_size=0.002, seed=int(rng.integers(2**31)))
    g = grasp.rank_grasps(_seen(BAR, rng), cfg, grasp_type="pinch")
    assert len(g.score) >= 3 and set(g.type) == {"pinch"}
    closing = g.rotation[:, :, 0]
    # Across the bar (x), not along it: the best straight across, the rest within 40 degrees,
    # the best as wide as the bar, each no wider than the bar's section under a slanted pad
    # (a / cos t + pad_width tan t).
    assert abs(closing[0, 0]) > np.cos(np.radians(10))
    assert np.all(np.abs(closing[:, 0]) > np.cos(np.radians(40)))
    assert np.all(g.rotation[:, 2, 2] < -0.999)  # straight down
    cos = np.abs(closing[:, 0])
    slanted = BAR[0] / cos + cfg.gripper.pad_width * np.sqrt(1 - cos**2) / cos
    assert abs(g.width[0] - BAR[0]) < 0.002
    assert np.all((g.width > BAR[0] - 0.002) & (g.width < slanted + 0.001))
    low = lowest_finger_point(g.position, g.rotation, g.width, cfg)
    assert np.all(low >= cfg.bench_z + cfg.tip_clearance - TIP_TOL)
    assert np.all(low <= cfg.bench_z + cfg.tip_clearance + 1e-3)
    # The best is near the middle of the bar (least torque on the lift).
    assert np.linalg.norm(g.position[0, :2] - CENTRE) < 0.02
    assert np.all(np.diff(g.score) <= 0) and np.all((g.score > 0) & (g.score <= 1))


def test_no_pinch_on_a_plate_wider_than_the_stroke_both_ways(rng):
    cfg = dataclasses.replace(grasp.GraspConfig(), top_k=5, seed=int(rng.integers(2**31)))
    plate = _seen((0.11, 0.11, 0.012), rng, side=False)
    g = grasp.rank_grasps(plate, cfg, grasp_type="pinch", exhaustive=True)
    assert len(g.score) == 0 and g.feasible == 0
    # Too wide, or a finger landing on the plate.
    assert g.rejected["no_pair"] + g.rejected["few_contacts"] + g.rejected["collision"] == g.candidates


@pytest.fixture(scope="module")
def bar_scene(tmp_path_factory):
    path = meshes.write_obj(tmp_path_factory.mktemp("bar") / "bar.obj", meshes.box(BAR))
    return scn.Scene("bar", (scn.PlacedObject("bar", path, CENTRE),))


def test_the_best_pinch_holds_the_bar_in_physics(bar_scene, rng):
    cfg = dataclasses.replace(grasp.GraspConfig(), top_k=1, voxel_size=0.002, seed=int(rng.integers(2**31)))
    g = grasp.rank_grasps(_seen(BAR, rng), cfg, grasp_type="pinch")
    fast = dataclasses.replace(tr.TrialConfig(), settle_time=0.1, lift_hold=0.1, final_hold=0.1)
    r = tr.run_trials(bar_scene, g.position, g.rotation, g.width, fast)
    assert r.failure.tolist() == ["none"] and r.success[0]
    assert "bench" not in r.first_contact[0]


def test_the_planner_falls_back_to_pinches_where_no_antipodal_pair_exists(rng):
    """Only the bar's top is seen: every normal points up, no pair is antipodal, and the plan
    takes pinches instead (the antipodal result is the known answer: nothing feasible)."""
    from jaxzms.grasping.planner import PlannerConfig, plan

    cloud = _seen(BAR, rng, side=False)
    cfg = dataclasses.replace(grasp.GraspConfig(), top_k=3, seed=int(rng.integers(2**31)))
    assert len(grasp.rank_grasps(cloud, cfg).score) == 0
    g, info = plan(cloud, cfg, PlannerConfig())
    assert info["tried"] == ["antipodal", "antipodal:fine", "pinch"] and info["stage"] == "pinch"
    assert len(g.score) >= 1 and set(g.type) == {"pinch"}
    g, info = plan(cloud, cfg, PlannerConfig(fallbacks=False))  # the listed type only
    assert info["tried"] == ["antipodal"] and info["stage"] == "" and len(g.score) == 0


def test_anchor_run_matches_a_loop_over_sorted_points(rng):
    """The footprint's run (`pinch.anchor_run`) against a plain loop: sort, walk out from the
    point nearest 0 while consecutive points are within the gap."""
    from jaxzms.grasping.candidates.pinch import anchor_run

    xs = rng.uniform(-0.04, 0.04, (64, 40))
    xs[rng.random(xs.shape) < 0.5] = np.inf  # points outside the footprint
    xs[0] = np.inf  # a row with none
    gap = 0.004
    lo, hi = anchor_run(xs, gap)
    for row, a, b in zip(xs, lo, hi):
        pts = np.sort(row[np.isfinite(row)])
        if not len(pts):
            assert np.isinf(a) and np.isinf(b)
            continue
        i = j = int(np.argmin(np.abs(pts)))
        while i > 0 and pts[i] - pts[i - 1] <= gap:
            i -= 1
        while j < len(pts) - 1 and pts[j + 1] - pts[j] <= gap:
            j += 1
        assert (a, b) == (pts[i], pts[j])


def test_parts_2d_matches_a_flood_fill_over_all_pairs(rng):
    """`pinch.parts_2d` against a breadth-first flood fill over the full distance matrix: the
    same partition of the points (labels may be numbered differently)."""
    from jaxzms.grasping.candidates.pinch import parts_2d

    xy = np.concatenate([rng.uniform(0, 0.08, (120, 2)), rng.normal(0.15, 0.004, (30, 2))])
    gap = 0.006
    labels = parts_2d(xy, gap)
    near = np.linalg.norm(xy[:, None] - xy[None], axis=2) <= gap
    oracle = np.full(len(xy), -1)
    for seed in range(len(xy)):
        if oracle[seed] >= 0:
            continue
        oracle[seed], todo = seed, [seed]
        while todo:
            i = todo.pop()
            for j in np.flatnonzero(near[i] & (oracle < 0)):
                oracle[j] = seed
                todo.append(j)
    assert len(set(oracle)) > 2  # the draw has several parts, not one
    same, same_oracle = labels[:, None] == labels[None], oracle[:, None] == oracle[None]
    assert np.array_equal(same, same_oracle)
    assert parts_2d(np.zeros((0, 2)), gap).shape == (0,)


def test_two_bars_side_by_side_are_pinched_one_at_a_time(rng):
    """Two 12 mm bars 20 mm apart: without the gap cut a 44 mm pinch across both fits the
    stroke; every pinch takes one bar."""
    cfg = dataclasses.replace(grasp.GraspConfig(), top_k=10, voxel_size=0.002, seed=int(rng.integers(2**31)))
    left, right = _seen(BAR, rng), _seen(BAR, rng) + np.array([0.032, 0.0, 0.0], np.float32)
    g = grasp.rank_grasps(np.concatenate([left, right]), cfg, grasp_type="pinch", exhaustive=True)
    assert len(g.score) >= 2
    cos = np.abs(g.rotation[:, 0, 0])
    slanted = BAR[0] / cos + cfg.gripper.pad_width * np.sqrt(1 - cos**2) / cos
    assert np.all(g.width < slanted + 0.001)


STICK = (0.008, 0.09, 0.008)
"""An 8 x 8 x 90 mm stick lying on the bench (a pencil): its top under the default pinch's least
footprint top (tips 3.5 mm up, contact from 4 mm above them, a 2 mm band: 9.5 mm)."""


def test_a_stick_lower_than_the_pinch_is_pinched_by_the_low_retry_and_held(tmp_path, rng):
    """The default pinch has no candidate on an 8 mm stick (the band is under MIN_BAND); the
    planner's `pinch:low` retry (`pinch.LOW`) closes across it with the tips 2 mm above the
    bench, as wide as the stick, and the best holds in physics without touching the bench."""
    from jaxzms.grasping.candidates.pinch import LOW
    from jaxzms.grasping.planner import PlannerConfig, plan

    cfg = dataclasses.replace(grasp.GraspConfig(), top_k=3, voxel_size=0.002, seed=int(rng.integers(2**31)))
    cloud = _seen(STICK, rng)
    base = grasp.rank_grasps(cloud, cfg, grasp_type="pinch", exhaustive=True)
    assert len(base.score) == 0 and base.rejected["no_pair"] == base.candidates
    g, info = plan(cloud, cfg, PlannerConfig(types=("pinch",)))
    assert info["stage"] == "pinch:low" and len(g.score) >= 1 and set(g.type) == {"pinch"}
    assert abs(g.width[0] - STICK[0]) < 0.002
    r = _tips_and_held(g, cfg, LOW, STICK, tmp_path)
    assert "bench" not in r.first_contact[0]


def _tips_and_held(g, cfg, retry: dict, size, tmp_path):
    """Check the best pinch's finger tips sit at the retry's height above the bench, then run it
    on the box `size` in physics (short holds) and check it held; the trial results."""
    tips = lowest_finger_point(g.position, g.rotation, g.width, dataclasses.replace(cfg, **retry))
    assert np.all(np.abs(tips - (cfg.bench_z + retry["tip_clearance"] + 0.0005)) < 1e-3)
    path = meshes.write_obj(tmp_path / "stick.obj", meshes.box(size))
    scene = scn.Scene("stick", (scn.PlacedObject("stick", path, CENTRE),))
    fast = dataclasses.replace(tr.TrialConfig(), settle_time=0.1, lift_hold=0.1, final_hold=0.1)
    r = tr.run_trials(scene, g.position[:1], g.rotation[:1], g.width[:1], fast)
    assert r.failure.tolist() == ["none"] and r.success[0]
    return r


THIN_STICK = (0.0055, 0.09, 0.0055)


def test_a_thinner_stick_is_pinched_by_the_thin_retry_and_held(tmp_path, rng):
    """A 5.5 mm stick is under even `pinch:low`'s least top (6 mm): the planner's next retry,
    `pinch:thin` (tips 2 mm above the bench, the contact from 0.5 mm above them), closes across
    it, and it holds in physics."""
    from jaxzms.grasping.candidates.pinch import LOW, THIN
    from jaxzms.grasping.planner import PlannerConfig, plan

    cfg = dataclasses.replace(grasp.GraspConfig(), top_k=3, voxel_size=0.002, seed=int(rng.integers(2**31)))
    cloud = _seen(THIN_STICK, rng)
    low = grasp.rank_grasps(cloud, dataclasses.replace(cfg, **LOW), grasp_type="pinch", exhaustive=True)
    assert len(low.score) == 0
    g, info = plan(cloud, cfg, PlannerConfig(types=("pinch",)))
    assert info["stage"] == "pinch:thin" and len(g.score) >= 1
    assert abs(g.width[0] - THIN_STICK[0]) < 0.002
    _tips_and_held(g, cfg, THIN, THIN_STICK, tmp_path)


def test_each_pinch_is_scored_from_its_own_parts_centroid(rng):
    """In clutter the centre term measures from the anchor's part, not the whole cloud: two bars
    0.3 m apart each get their best pinch across their own middle, and every candidate's score
    equals the formula with its part's centroid (NumPy over the points above the contact limit)."""
    from jaxzms.grasping.candidates import pinch
    from jaxzms.grasping.sensing import sense

    cfg = dataclasses.replace(grasp.GraspConfig(), voxel_size=0.002, seed=int(rng.integers(2**31)))
    far = np.array([0.0, 0.3, 0.0])
    cloud = np.vstack([_seen(BAR, rng), _seen(BAR, rng) + far])
    scene = sense(cloud, cfg)
    cand = pinch.generate(scene, cfg)
    pts = np.asarray(scene.cloud, np.float64)
    p = cfg.params(cfg.contact_capacity)
    above = pts[pts[:, 2] >= cfg.bench_z + p.tip_clearance + 0.0005 + p.tip_contact]
    ok = np.flatnonzero(cand.valid)
    assert len(ok) > 4
    bars = [np.asarray(CENTRE), np.asarray(CENTRE) + far[:2]]
    for i in ok:
        mine = bars[int(np.argmin([np.linalg.norm(cand.centre[i, :2] - b) for b in bars]))]
        part = above[np.linalg.norm(above[:, :2] - mine, axis=1) < 0.1]
        d = np.linalg.norm(cand.centre[i, :2] - part[:, :2].mean(0))
        b = part[:, 2].max() - (cfg.bench_z + p.tip_clearance + 0.0005 + p.tip_contact)  # the band: flat tops
        want = (np.exp(-d / pinch.CENTRE_SCALE) * b / (b + pinch.BAND_SCALE)
                * (1 - cand.width[i] / cfg.gripper.stroke))
        assert cand.score[i] == pytest.approx(want, rel=1e-6, abs=1e-9)
    for bar in bars:  # the best of each bar is across its middle
        near = ok[np.linalg.norm(cand.centre[ok, :2] - bar, axis=1) < 0.1]
        best = near[np.argmax(cand.score[near])]
        assert np.linalg.norm(cand.centre[best, :2] - bar) < 0.02
