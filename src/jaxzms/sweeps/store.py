"""The resumable group store every sweep writes through.

A sweep is a list of *groups* (frozen dataclasses with a `key`); each finished group's rows go
atomically to `OUT/groups/<key>.csv`, a rerun skips the groups whose file exists (so a run
killed at any moment, SIGKILL included, loses nothing it finished and computes nothing twice),
and `OUT/results.csv` is rebuilt from the group files, in the order asked for.
`OUT/metadata.json` describes the whole sweep.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
from pathlib import Path

from jaxzms.io.atomic import write_csv, write_json


def hashed_key(label: str, *fields: str) -> str:
    """A group file's name: a readable label, then 8 hex digits of the SHA-1 of its exact
    fields (joined by "|"), so labels that round alike never collide."""
    return f"{label}_" + hashlib.sha1("|".join(fields).encode()).hexdigest()[:8]


def groups_folder(out) -> Path:
    """OUT/groups, created."""
    gdir = Path(out) / "groups"
    gdir.mkdir(parents=True, exist_ok=True)
    return gdir


def write_metadata(out, todo: list, extra: dict | None = None) -> None:
    """OUT/metadata.json: every group (its fields and key), then `extra`."""
    write_json(Path(out) / "metadata.json",
               {"groups": [dataclasses.asdict(g) | {"key": g.key} for g in todo], **(extra or {})})


def write_rows(path: Path, rows: list[dict], columns) -> None:
    """Write `rows` as a CSV of `columns`, atomically (`io.atomic.write_csv`)."""
    write_csv(path, rows, columns)


def read_rows(path: Path) -> list[dict]:
    """Rows of a group or results CSV (a group file of before the `max_nn` -> `cell_capacity`
    rename reads as the new column)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        if "max_nn" in row:
            row["cell_capacity"] = row.pop("max_nn")
    return rows


def is_done(gdir: Path, group) -> bool:
    """Whether `group`'s file exists in `gdir`."""
    return (Path(gdir) / f"{group.key}.csv").exists()


def write_group(gdir: Path, group, rows: list[dict], columns) -> None:
    """Write a finished group's rows to `gdir/<key>.csv`, atomically: a rerun skips it."""
    write_rows(Path(gdir) / f"{group.key}.csv", rows, columns)


def write_results(out, todo: list, columns) -> int:
    """Rebuild OUT/results.csv from the group files, in the order asked for; returns its rows."""
    gdir = Path(out) / "groups"
    rows = [r for g in todo if is_done(gdir, g) for r in read_rows(gdir / f"{g.key}.csv")]
    write_rows(Path(out) / "results.csv", rows, columns)
    return len(rows)


def progress_bar(progress: bool = True):
    """A sweep's progress bar (rich): description, bar, groups done / all, elapsed, left."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    return Progress(TextColumn("{task.description}"), BarColumn(),
                    TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(), TimeRemainingColumn(),
                    disable=not progress, transient=False)


__all__ = ["groups_folder", "hashed_key", "is_done", "progress_bar", "read_rows", "write_group",
           "write_metadata", "write_results", "write_rows"]
