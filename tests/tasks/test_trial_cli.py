"""`jaxzms trial`: scan -> LoCoMo -> trials in physics, from a mesh or a scan folder."""

import csv
import json

import numpy as np
import trimesh

from jaxzms import cli

COLUMNS = {"rank", "score", "success", "failure", "lift_height_m"}


def _box_mesh(path, rng):
    """A box a 2F-85 can hold across two faces: 40-60 mm wide, 60-90 mm tall."""
    size = rng.uniform([0.04, 0.04, 0.06], [0.06, 0.06, 0.09])
    trimesh.creation.box(extents=size).export(path)
    return path


def _rows(folder):
    with open(folder / "trials.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_trial_of_a_user_mesh_writes_one_row_per_trial(tmp_path, rng):
    mesh = _box_mesh(tmp_path / "box.stl", rng)
    out = tmp_path / "trial"
    cli.main(["trial", "--object", str(mesh), "--top-k", "3", "--out", str(out)])
    rows = _rows(out)
    assert len(rows) == 3 and COLUMNS <= set(rows[0])
    assert [int(r["rank"]) for r in rows] == [1, 2, 3]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 3 and summary["k"] == 3
    assert summary["success_at_1"] == float(rows[0]["success"] == "1")
    # A plain box across its faces: the best grasp holds (judged by simulated contact).
    assert rows[0]["success"] == "1" and float(rows[0]["lift_height_m"]) >= 0.1
    held = [r for r in rows if r["success"] == "1"]
    assert all(r["failure"] == "none" for r in held)
    # Every first contact is placed on the sensed data (grasp_trials.attribute_first_contacts).
    from jaxzms.tasks.trials import CONTACT_PLACES

    assert all(r["first_contact_in"] in (*CONTACT_PLACES, "") for r in rows)
    assert all((r["first_contact_in"] != "") == (r["first_contact"] != "") for r in rows)
    assert summary["failed_first_contact_in"] is not None
    grasps = json.loads((out / "grasps.json").read_text())
    np.testing.assert_allclose([g["score"] for g in grasps["grasps"][:3]], [float(r["score"]) for r in rows],
                               rtol=1e-6)


def test_trial_of_a_scan_folder_grasps_the_scanned_scene(tmp_path, rng):
    mesh = _box_mesh(tmp_path / "box.stl", rng)
    scan = tmp_path / "scan"
    cli.main(["scan", "--object", str(mesh), "--out", str(scan)])
    out = tmp_path / "trial"
    cli.main(["trial", str(scan), "--top-k", "2", "--trials-per-grasp", "2", "--ranker", "locomo",
              "--out", str(out)])
    rows = _rows(out)
    assert len(rows) == 4 and [int(r["trial"]) for r in rows] == [0, 1, 0, 1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["source"] == str(scan) and summary["trials_per_grasp"] == 2
    assert summary["failures"]["none"] == sum(r["success"] == "1" for r in rows)
