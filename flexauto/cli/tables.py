"""Tables the commands print (rich)."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from flexauto.assembly.dh import DHTable

__all__ = ["print_dh"]


def print_dh(console: Console, table: DHTable) -> None:
    """Print a D-H table with its base and tool transforms."""
    dh = Table(
        "joint",
        "alpha \\[rad]",
        "a \\[m]",
        "theta \\[rad]",
        "d \\[m]",
        title="D-H table (modified, Craig) with base and tool transforms",
    )
    for row in table.rows:
        dh.add_row(
            row.joint, f"{row.alpha:.6f}", f"{row.a:.6f}", f"{row.theta:.6f}", f"{row.d:.6f}"
        )
    console.print(dh)
    console.print(f"base: {table.base}\ntool: {table.tool}")
