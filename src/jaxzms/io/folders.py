"""Output folders that are complete or visibly not: staged beside, swapped in whole.

A command's output folder (`jaxzms scan|cloud|zms|demo --out`, a scan's `--export-views`) is
written into a hidden sibling, `.NAME.jaxzms-PID-TOKEN`, and only once every file is there is it
swapped in place of the old folder in one step (Linux's renameat2 RENAME_EXCHANGE; elsewhere:
the old folder renamed away, the new one renamed in, the old one deleted). So a reader, and a
run killed at any instant (SIGKILL included), finds the old folder whole or the new one whole,
never a mix; what a killed run leaves are hidden siblings, which the next write of that folder
deletes. `summary.json`, written last, is also the folder's completion marker: readers
(`check_complete`, `io.read_cloud` of a folder or of its cloud.pcd) refuse a folder without one
beside other outputs, or missing a file its summary lists.

Where the folder cannot be swapped (a mount point, or a parent that is not writable) the files
are staged inside it and moved in by the marker protocol: summary.json removed first, the files
moved, summary.json last; a reader in between finds an incomplete folder and refuses it.

Only a folder that is empty or holds nothing but what jaxzms writes is ever replaced: `--out ~`
is refused, not emptied.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import re
import secrets
import shutil
from pathlib import Path

from jaxzms.io.atomic import default_mode

SUMMARY = "summary.json"
"""The completion marker of an output folder: written last, listing the folder's files."""

CLOUD = "cloud.pcd"
OUTPUT_FILES = frozenset({CLOUD, "zms_array.txt", "zm_cloud.pcd", "zms_demo.pcd", "results.npz", SUMMARY})
"""What `outputs.write_zms_outputs` writes."""

CAPTURE_FILES = frozenset({"intrinsics.json", "poses.json", "joints.csv"})
"""What a scan's `--export-views` writes besides its view_NN images."""

TRIAL_FILES = frozenset({"trials.csv", "trials.png", "trajectories.npz", "grasps.json", "grasps.ply"})
"""What `jaxzms trial` writes besides its summary.json and its scan/ folder."""

CLEARING_FILES = frozenset({"attempts.csv", "clearing.png"})
"""What `jaxzms clear` writes besides its summary.json."""

_STAGE = "jaxzms-"
_STAGING = r"jaxzms-(old-|partial-)?(\d+)-[0-9a-f]+"
_OWNED = re.compile(rf"^(world_\d{{3,}}|view_\d{{2,}}\.(png|npy)|\..+\.tmp|\..*{_STAGING})$")
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def owned(name: str) -> bool:
    """Whether a folder entry is one a jaxzms writer makes (so replacing it loses nothing)."""
    return (name in OUTPUT_FILES or name in CAPTURE_FILES or name in TRIAL_FILES or name in CLEARING_FILES
            or name == "scan"
            or bool(_OWNED.match(name)))


@contextlib.contextmanager
def staged_folder(target, *, flag: str = "--out", in_place: bool | None = None):
    """Write a folder whole: yields an empty staging folder; on a clean exit it replaces
    `target` in one step (see the module docstring), on an error it is deleted and `target` is
    left as it was.

    Args:
      target: the folder to (re)place; its parents are created.
      flag: the option that named it, for error messages.
      in_place: stage inside `target` and commit by the marker protocol (None: only where it
        cannot be swapped: a mount point, or a parent that is not writable).

    Raises:
      ValueError: `target` is a file, or a folder holding entries no jaxzms writer makes.
    """
    target = Path(os.path.abspath(target))
    if target.is_symlink():  # replace what it points to, not the link
        target = target.resolve()
    if not target.name:
        raise ValueError(f"{flag} {target}: cannot replace a filesystem root: give a folder inside it")
    _check_replaceable(target, flag)
    target.parent.mkdir(parents=True, exist_ok=True)
    if in_place is None:
        in_place = os.path.ismount(target) or not os.access(target.parent, os.W_OK | os.X_OK)
    in_place = in_place and target.is_dir()
    home = target if in_place else target.parent
    _remove_stale(home, "" if in_place else target.name)
    staging = home / _stage_name("" if in_place else target.name, "partial-" if in_place else "")
    os.mkdir(staging, default_mode(directory=True))
    try:
        yield staging
        _fsync(staging)
        (_commit_in_place if in_place else _commit_swap)(staging, target)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)


def _stage_name(name: str, kind: str = "") -> str:
    return f".{name}.{_STAGE}{kind}{os.getpid()}-{secrets.token_hex(4)}" if name else \
        f".{_STAGE}{kind}{os.getpid()}-{secrets.token_hex(4)}"


def _check_replaceable(target: Path, flag: str) -> None:
    if not target.exists():
        return
    if not target.is_dir():
        raise ValueError(f"{flag} {target}: exists and is not a folder")
    foreign = sorted(e for e in os.listdir(target) if not owned(e))
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise ValueError(f"{flag} {target}: will not replace a folder that holds what jaxzms did not "
                         f"write ({shown}): give a new or empty folder")


def process_alive(pid: int) -> bool:
    """Whether a process of this id runs (POSIX; elsewhere always True: nothing is deleted)."""
    if os.name != "posix":
        return True  # no safe probe: leave it
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale(home: Path, name: str) -> None:
    """Delete what killed writes of `name` left in `home` (stagings of processes now gone)."""
    pattern = re.compile(rf"^\.{re.escape(name + '.' if name else '')}{_STAGING}$")
    with contextlib.suppress(OSError):
        for entry in os.listdir(home):
            m = pattern.match(entry)
            if m and not process_alive(int(m.group(2))):
                shutil.rmtree(home / entry, ignore_errors=True)


def exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):  # this filesystem or kernel cannot
        return False
    raise OSError(err, f"cannot swap {a} into place: {os.strerror(err)}", str(b))


def _commit_swap(staging: Path, target: Path) -> None:
    if not target.exists():
        os.rename(staging, target)
        _fsync(target.parent)
        return
    with contextlib.suppress(OSError):  # keep the old folder's mode (a shared folder's group bits)
        os.chmod(staging, os.stat(target).st_mode & 0o7777)
    if not exchange(staging, target):
        old = target.parent / _stage_name(target.name, "old-")
        os.rename(target, old)
        try:
            os.rename(staging, target)
        except OSError:
            os.rename(old, target)  # put the old folder back: nothing lost
            raise
        staging = old
    shutil.rmtree(staging, ignore_errors=True)  # the old folder, now under the staging name
    _fsync(target.parent)


def _commit_in_place(staging: Path, target: Path) -> None:
    """Marker protocol: summary.json away first, the files in, summary.json last."""
    (target / SUMMARY).unlink(missing_ok=True)
    new = set(os.listdir(staging))
    for entry in os.listdir(target):
        path = target / entry
        stale = owned(entry) and entry not in new and (not entry.startswith(".") or entry.endswith(".tmp"))
        if path != staging and stale:
            _remove(path)
    for entry in sorted(new - {SUMMARY}, key=lambda e: (e == CLOUD, e)):  # the cloud last, then the marker
        if (target / entry).is_dir():
            shutil.rmtree(target / entry)
        os.replace(staging / entry, target / entry)
    if SUMMARY in new:
        os.replace(staging / SUMMARY, target / SUMMARY)
    staging.rmdir()
    _fsync(target)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def _fsync(folder: Path) -> None:
    """Flush a folder's entries to disk (POSIX; a no-op where folders cannot be opened)."""
    with contextlib.suppress(OSError, AttributeError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def incomplete_reason(folder) -> str | None:
    """Why `folder` is not a complete jaxzms output folder, or None if it is one (or holds no
    jaxzms outputs at all: a folder with only a cloud.pcd is a user's cloud)."""
    folder = Path(folder)
    try:
        entries = set(os.listdir(folder))
    except OSError as err:
        return f"cannot list it ({err.strerror})"
    torn = sorted(e for e in entries if e.startswith(".") and e.endswith(".tmp"))
    if torn:
        return f"it holds {torn[0]}, a file an interrupted write left: the run that wrote it was killed"
    if SUMMARY not in entries:
        ours = sorted(entries & (OUTPUT_FILES - {CLOUD}))
        if not ours:
            return None
        return (f"it holds {', '.join(ours)} but no {SUMMARY}, which every jaxzms run writes last: the run "
                "that wrote it was interrupted (rerun it; to use its cloud anyway, copy the file elsewhere)")
    try:
        doc = json.loads((folder / SUMMARY).read_text())
    except (OSError, ValueError) as err:
        return f"its {SUMMARY} is unreadable ({err})"
    files = doc.get("files", {}) if isinstance(doc, dict) else {}
    listed = files.values() if isinstance(files, dict) else files
    missing = sorted(str(n) for n in listed if isinstance(n, str) and n not in entries)
    if missing:
        return f"its {SUMMARY} lists {', '.join(missing)}, which is missing: the folder is incomplete"
    return None


def check_complete(folder) -> Path:
    """`folder` if it is a complete output folder (`incomplete_reason`), else ValueError."""
    folder = Path(folder)
    if not folder.exists():
        raise FileNotFoundError(f"no such file or folder: {folder}")
    reason = incomplete_reason(folder)
    if reason is not None:
        raise ValueError(f"{folder}: incomplete output folder: {reason}")
    return folder


def folder_cloud(folder) -> Path:
    """The cloud.pcd of a complete output folder (`check_complete`), with a message naming the
    worlds where the folder holds several."""
    folder = check_complete(folder)
    pcd = folder / CLOUD
    if pcd.is_file():
        return pcd
    worlds = sorted(p.name for p in folder.glob("world_*") if p.is_dir())
    if worlds:
        raise ValueError(f"{folder}: no {CLOUD} here: it holds {len(worlds)} worlds ({worlds[0]} ... "
                         f"{worlds[-1]}): give one of them")
    raise ValueError(f"{folder}: no {CLOUD} in this folder (is it a jaxzms scan output?)")


__all__ = [
    "CAPTURE_FILES", "CLEARING_FILES", "CLOUD", "OUTPUT_FILES", "SUMMARY", "TRIAL_FILES",
    "check_complete", "exchange", "folder_cloud", "incomplete_reason", "owned", "process_alive",
    "staged_folder"
]
