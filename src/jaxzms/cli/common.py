"""What every subcommand module shares: the console, tables, and the CLI's Literal choices."""

from __future__ import annotations

import math
from typing import Literal

Resolution = Literal["1280x720", "848x480", "640x480", "424x240"]
Layout = Literal["drop", "grid"]
Backend = Literal["mujoco", "mjx", "mjx-warp"]


def console():
    from rich.console import Console

    return Console(stderr=True)


def table(title: str, columns, rows, justify: str = "right"):
    from rich.table import Table

    table = Table(title=title)
    for col in columns:
        table.add_column(col, justify=justify)
    for row in rows:
        table.add_row(*map(str, row))
    console().print(table)


def mm(metres: float) -> str:
    return "-" if math.isnan(metres) else f"{metres * 1e3:.4f}"


def warn_blind(blind) -> None:
    for w, v, seen in blind:
        console().print(f"[yellow]warning: world {w} view {v + 1} sees only {seen} object pixels")


__all__ = ["Backend", "Layout", "Resolution", "console", "mm", "table", "warn_blind"]
