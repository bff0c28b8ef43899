"""MovingAI ``.scen`` scenario files: the start and goal of each agent of one-shot MAPF benchmarks.

The format (https://movingai.com/benchmarks/formats.html) is a ``version <number>`` line, then one
tab-separated line per agent: bucket, map file, map width, map height, start x, start y, goal x,
goal y and the optimal single-agent path length (a real number: octile on 8-connected maps).
``x`` is the column and ``y`` the row, so agent cells are ``y * width + x`` of a layout read from
the same map with :func:`agvsim.layout.load_movingai`. Malformed files are rejected with a
:class:`ScenError` naming the file, line and field.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from ..layout import Layout, LayoutError
from ..layout.cells import where

_FIELDS = ("bucket", "map", "width", "height", "start x", "start y", "goal x", "goal y", "optimal length")


class ScenError(LayoutError):
    """A ``.scen`` file that cannot be used; the message names the file, line and field."""


@dataclass(frozen=True)
class ScenAgent:
    """One line of a scenario file."""

    line: int
    """Line number in the file (1-based), for error messages."""
    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    """``(x, y)``: column and row of the start cell."""
    goal: tuple[int, int]
    """``(x, y)``: column and row of the goal cell."""
    optimal: float
    """Optimal single-agent path length the benchmark lists."""


@dataclass(frozen=True)
class ScenFile:
    """A parsed scenario file: its path, version and agents in file order."""

    path: Path
    version: str
    agents: tuple[ScenAgent, ...]

    def cells(self, layout: Layout, n_agents: int | None = None) -> tuple[list[int], list[list[int]]]:
        """Start cells and single-goal sequences of the first ``n_agents`` agents on ``layout``.

        Raises :class:`ScenError` when the map size differs from the layout or a start or goal
        is not a passable cell.
        """
        agents = self.agents if n_agents is None else self.agents[:n_agents]
        if n_agents is not None and n_agents > len(self.agents):
            raise ScenError(f"{self.path}: asked for {n_agents} agents but the file has {len(self.agents)}")
        starts, goals = [], []
        for a in agents:
            if (a.width, a.height) != (layout.width, layout.height):
                raise ScenError(
                    f"{self.path} line {a.line}: map is {a.width}x{a.height} (width x height) but layout "
                    f"'{layout.name}' is {layout.width}x{layout.height}"
                )
            cells = []
            for label, (x, y) in (("start", a.start), ("goal", a.goal)):
                if not (0 <= x < layout.width and 0 <= y < layout.height):
                    raise ScenError(f"{self.path} line {a.line}: {label} (x {x}, y {y}) is off the map")
                cell = y * layout.width + x
                if not layout.passable[cell]:
                    raise ScenError(
                        f"{self.path} line {a.line}: {label} (x {x}, y {y}) = {where(y, x)} is not passable"
                    )
                cells.append(cell)
            starts.append(cells[0])
            goals.append([cells[1]])
        return starts, goals


def load_scen(path: str | os.PathLike) -> ScenFile:
    """Read a MovingAI ``.scen`` file (see the module docstring for the format)."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise ScenError(f"{path}: scenario file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenError(f"{path}: cannot read scenario file: {err}") from None
    words = lines[0].split() if lines else []
    if len(words) != 2 or words[0] != "version" or not _is_number(words[1]):
        got = repr(lines[0]) if lines else "an empty file"
        raise ScenError(f"{path} line 1: expected 'version <number>', got {got}")
    agents = []
    for number, text in enumerate(lines[1:], start=2):
        if not text.strip():
            continue
        agents.append(_agent(path, number, text))
    if not agents:
        raise ScenError(f"{path}: no agent lines after the version line")
    return ScenFile(path, words[1], tuple(agents))


def _agent(path: Path, number: int, text: str) -> ScenAgent:
    parts = text.rstrip("\r\n").split("\t")
    if len(parts) != len(_FIELDS):
        raise ScenError(
            f"{path} line {number}: expected {len(_FIELDS)} tab-separated fields "
            f"({', '.join(_FIELDS)}), got {len(parts)}"
        )
    ints = []
    for k in (0, 2, 3, 4, 5, 6, 7):
        value = parts[k].strip()
        if not value.isdecimal():
            raise ScenError(
                f"{path} line {number}: field '{_FIELDS[k]}' must be a non-negative integer, got {value!r}"
            )
        ints.append(int(value))
    bucket, width, height, sx, sy, gx, gy = ints
    if width < 1 or height < 1:
        raise ScenError(f"{path} line {number}: map width and height must be >= 1, got {width}x{height}")
    for label, x, y in (("start", sx, sy), ("goal", gx, gy)):
        if x >= width or y >= height:
            raise ScenError(
                f"{path} line {number}: {label} (x {x}, y {y}) is outside the {width}x{height} map"
            )
    if not _is_number(parts[8].strip()):
        raise ScenError(
            f"{path} line {number}: field 'optimal length' must be a number, got {parts[8].strip()!r}"
        )
    return ScenAgent(number, bucket, parts[1].strip(), width, height, (sx, sy), (gx, gy), float(parts[8]))


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False
