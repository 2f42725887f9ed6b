"""Atomic file writes: a reader sees the old file or the whole new one, never a torn one.

Files get the mode an ordinary `open()` gives (0o666 less the umask, 0644 usually), as PCL's
and NumPy's writers do, not the 0600 of the temporary file they are written through.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


def umask() -> int:
    """The process's umask, read without changing it where the OS allows (Linux's
    /proc/self/status: thread-safe); elsewhere set and restored at once."""
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def default_mode(directory: bool = False) -> int:
    """The mode `open()` (0o666) or `mkdir()` (0o777) would give a new file or folder now."""
    return (0o777 if directory else 0o666) & ~umask()


@contextlib.contextmanager
def atomic_open(path, mode: str = "wb"):
    """Open a temporary file beside `path`; on success fsync, give it the umask's mode and rename
    it over `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, default_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_json(path, data: dict) -> Path:
    """Write JSON atomically (indent 2, sorted keys; NumPy scalars as floats)."""
    import json

    with atomic_open(path, "w") as f:
        json.dump(data, f, indent=2, sort_keys=True, default=float)
        f.write("\n")
    return Path(path)


def write_csv(path, rows, columns, *, lineterminator: str = "\r\n") -> Path:
    """Write `rows` (dicts keyed by `columns`) as a CSV with a header, atomically: the one CSV
    writer of jaxzms's tables (trials.csv, attempts.csv, sweep results). `lineterminator` is
    the csv module's (its default, CRLF) unless a file has always used another."""
    import csv
    import io

    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator=lineterminator)
    writer.writeheader()
    writer.writerows(rows)
    with atomic_open(path, "w") as f:
        f.write(buf.getvalue())
    return Path(path)


__all__ = [
    "atomic_open", "default_mode", "umask", "write_csv", "write_json"
]
