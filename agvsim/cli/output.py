"""Where every command prints results: one console, one JSON printer, tables that stay readable.

Every command that prints results takes ``--json`` and then prints :func:`print_json` instead
of a table. Tables are rich tables whose cells wrap rather than end in an ellipsis, so they stay
readable at 80 columns and when stdout is a pipe or a file (rich then assumes 80 columns).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence

from rich.console import Console
from rich.table import Table

console = Console()


def _plain(value):
    """``value`` as JSON can hold it: NaN and infinities become null, paths and such strings."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if value is None or isinstance(value, bool | int | str):
        return value
    if hasattr(value, "item"):  # numpy scalars
        return _plain(value.item())
    return str(value)


def print_json(data) -> None:
    """``data`` as strict JSON (no NaN) on stdout, for ``--json``."""
    print(json.dumps(_plain(data), indent=2))


def table(title: str | None, headers: Sequence[str], rows: Sequence[Sequence[str]], first_left: bool = True):
    """A rich table whose cells fold instead of ending in an ellipsis; numbers right-aligned.

    The table is at least as wide as the longest word of its title (up to the console's width), so
    a title naming a file wraps between words instead of folding the name (``generalist-5agv-lstm.``
    / ``pt``) over a narrow table."""
    widest = max((len(word) for word in title.split()), default=0) if title else 0
    out = Table(title=title, min_width=widest + 2 if widest else None)
    for k, header in enumerate(headers):
        out.add_column(header, justify="left" if first_left and k == 0 else "right", overflow="fold")
    for row in rows:
        out.add_row(*row)
    return out


def fmt(value) -> str:
    """One cell: floats with one decimal and thousands separators, the rest as they print."""
    if isinstance(value, float):
        return "nan" if value != value else f"{value:,.1f}"
    return str(value)


def print_pairs(title: str, pairs: Mapping, as_json: bool) -> None:
    """A flat result (a run's summary, a render's report) as JSON or as a two-column table."""
    if as_json:
        print_json(pairs)
        return
    rows = [(str(k), fmt(v)) for k, v in pairs.items() if not isinstance(v, Mapping)]
    console.print(table(title, ("", "value"), rows))


def print_bench(
    bench: str, title: str, rows: list[dict], columns: dict[str, Callable[[dict], str]], as_json: bool
) -> None:
    """A benchmark's rows as JSON (with the machine they were measured on) or as a table.

    ``columns`` maps each header to a function that formats one row's cell.
    """
    if as_json:
        from ..bench import machine

        print_json({"bench": bench, "machine": machine(), "results": rows})
        return
    console.print(
        table(title, list(columns), [[f(row) for f in columns.values()] for row in rows], first_left=False)
    )
