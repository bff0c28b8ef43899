"""Where every command prints: one console, and one way to print a benchmark."""

from __future__ import annotations

import json
from collections.abc import Callable

from rich.console import Console
from rich.table import Table

console = Console()


def print_bench(
    bench: str, title: str, rows: list[dict], columns: dict[str, Callable[[dict], str]], json_out: bool
) -> None:
    """A benchmark's rows as JSON (with the machine they were measured on) or as a table.

    ``columns`` maps each header to a function that formats one row's cell.
    """
    if json_out:
        from ..bench import machine

        print(json.dumps({"bench": bench, "machine": machine(), "results": rows}, indent=2, default=str))
        return
    table = Table(title=title)
    for header in columns:
        table.add_column(header, justify="right")
    for row in rows:
        table.add_row(*(fmt(row) for fmt in columns.values()))
    console.print(table)
