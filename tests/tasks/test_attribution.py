"""Failures that explain themselves (`grasp_trials.attribute_first_contacts`): where a trial's
first gripper contact lay on the sensed data, on hand-built trials whose answer is known: a
point of the cloud, a voxel of unknown space, free space, an object that moved before the
approach, the bench, and a point carried back through the object's rotation."""

import types

import numpy as np

from jaxzms.common.rotations import axis_angle_to_matrix, matrix_to_quat
from jaxzms.sim.scene import BASE_IN_WORLD
from jaxzms.tasks.trials import CONTACT_PLACES, attribute_first_contacts

S = 10
"""Samples per trial; the approach starts at sample 4, the contacts come at sample 6."""


def _trials(home, cases):
    """Trials (first_contact, contact point base_link, object pose at the contact sample (pos
    world, quat wxyz), object position at the approach's start) with the object at `home`
    (world) at first."""
    unit = np.array([1.0, 0, 0, 0])
    n = len(cases)
    pose = np.tile(np.append(home, unit), (n, S, 1, 1))
    points = np.full((n, 3), np.nan)
    first, at = [], np.full(n, np.nan)
    for t, (what, point, now, start) in enumerate(cases):
        first.append(what)
        if point is not None:
            points[t], at[t] = point, (6 + 1) * 0.1  # sample 6
        if now is not None:  # at the contact's sample only: a sample off by one sees `home`
            pose[t, 6, 0] = now
        if start is not None:
            pose[t, 4:, 0, :3] = start
    return types.SimpleNamespace(
        success=np.zeros(n, bool), first_contact=np.array(first, dtype=str), first_contact_point=points,
        first_contact_s=at, target=np.zeros(n, int), sample_time=(np.arange(S) + 1) * 0.1,
        object_pose=pose, phases={"settle": (0, 4), "approach": (4, 8)})


def test_each_first_contact_is_placed_where_it_lay_on_the_sensed_data(rng):
    cloud_home = rng.normal(0, 0.01, (200, 3))
    # Unknown space on a 4 mm grid, 8 cm below the cloud (so no cell is within 3 mm of it).
    cells = np.stack(np.meshgrid(*[np.arange(-3, 4)] * 3, indexing="ij"), -1).reshape(-1, 3)
    unknown_home = 0.004 * cells[rng.choice(len(cells), 50, replace=False)] + [0.0, 0.0, -0.08]
    free = np.array([0.0, 0.08, 0.0])  # 8 cm from anything sensed or unknown
    angle = rng.uniform(0.5, 2.5)
    turn = axis_angle_to_matrix([0, 0, 1], angle)
    home = np.append(rng.uniform([0.35, -0.05], [0.45, 0.05]), 0.02) + BASE_IN_WORLD
    shift = np.array([0.01, -0.02, 0.0])  # during the grasp, after the approach began
    turned = np.append(home + shift, matrix_to_quat(turn))
    i, j = int(rng.integers(len(cloud_home))), int(rng.integers(len(unknown_home)))
    base = home - BASE_IN_WORLD
    cases = [
        ("finger1>target", base + cloud_home[i], None, None),  # on a sensed point
        ("finger2>target", base + unknown_home[j], None, None),  # in unknown space
        ("finger1>target", base + free, None, None),  # seen free: the model was wrong
        ("palm>target", base + cloud_home[i], None, home + [0.012, 0, 0]),  # moved 12 mm first
        ("finger1>bench", base + [0, 0, -0.02], None, None),
        ("", None, None, None),
        # The object turned and slid before the touch: the point is carried back with it.
        ("finger2>target", base + shift + turn @ cloud_home[i], turned, None),
        ("finger2>target", base + shift + turn @ unknown_home[j], turned, None),
        # Inside an unknown cell but off its centre (1.9 mm along each axis: 3.3 mm from it).
        ("finger1>target", base + unknown_home[j] + 0.0019, None, None),
    ]
    res = _trials(home, cases)
    got = attribute_first_contacts(res, base + cloud_home, base + unknown_home, voxel=0.003)
    want = ["sensed", "unknown", "unsensed", "moved", "bench", "", "sensed", "unknown", "unknown"]
    assert got.tolist() == want
    assert set(got) - {""} <= set(CONTACT_PLACES)
    # Without the unknown space, the unknown-space touch is a model error.
    assert attribute_first_contacts(res, base + cloud_home, None, voxel=0.003)[1] == "unsensed"
