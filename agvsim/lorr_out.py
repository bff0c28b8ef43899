"""LoRR's output JSON from a played :class:`~agvsim.lorr_world.LorrWorld`, and its paths replayed.

The start kit's visualiser and evaluation tools read this file (``Input_Output_Format.md``,
"Output File"). A robot's path is a string of segments of ``window`` ticks each,
``[(t,row,col,ori,counter):(A d,A d,...)]``: the segment's first tick, the robot's state then
(cell, orientation 0 east .. 3 north, ticks already spent in its current action) and its actions
run-length coded (``F`` forward, ``R`` clockwise, ``C`` counter-clockwise, ``W`` wait). A forward
or rotate action completes after ``agentCounter`` ticks of it; a wait tick in between pauses it.

:func:`replay` plays such actions by those rules and refuses a step off the map or into an
obstacle; :func:`check_paths` replays every robot of an output and refuses two robots on one
cell or swapping cells, so an output can be proved to be valid moves.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .layout import Layout
from .layout.cells import where
from .lorr import LorrProblem

WINDOW = 1000
"""Ticks per path segment: the start kit's ``--outputActionWindow`` default."""
_STEP = {0: (0, 1), 1: (1, 0), 2: (0, -1), 3: (-1, 0)}  # (row, col) of a forward step per orientation
_SEGMENT = re.compile(r"\[\((\d+),(\d+),(\d+),([0-3]),(\d+)\):\(([^)]*)\)\]")
_ORIENTATION_NAMES = "ESWN"


class PathError(ValueError):
    """A LoRR path that is not valid moves; the message names the robot and the tick."""


@dataclass(frozen=True)
class State:
    """A robot's LoRR state after a tick: cell, orientation, ticks into its action, the action."""

    cell: int
    ori: int
    counter: int = 0
    action: str = ""


def replay(layout: Layout, start: State, actions: list[str], counter: int, robot: int = 0) -> list[State]:
    """The states after each of ``actions`` from ``start``, by LoRR's action model (module docstring)."""
    states, s = [], start
    for tick, a in enumerate(actions):
        if a not in "FRCW":
            raise PathError(f"robot {robot} tick {tick}: unknown action {a!r}")
        if s.counter and a == "W":  # a wait pauses the action in progress
            states.append(s)
            continue
        if s.counter and a != s.action:
            raise PathError(f"robot {robot} tick {tick}: {a} while {s.action} is in progress")
        if a == "W":
            s = State(s.cell, s.ori)
        elif s.counter + 1 < counter:
            s = State(s.cell, s.ori, s.counter + 1, a)
        elif a == "F":
            r, c = layout.rc(s.cell)
            dr, dc = _STEP[s.ori]
            r, c = int(r) + dr, int(c) + dc
            if (
                not (0 <= r < layout.height and 0 <= c < layout.width)
                or not layout.passable[layout.cell(r, c)]
            ):
                raise PathError(f"robot {robot} tick {tick}: forward into {where(r, c)}, not a free cell")
            s = State(layout.cell(r, c), s.ori)
        else:
            s = State(s.cell, (s.ori + (1 if a == "R" else -1)) % 4)
        states.append(s)
    return states


def compress(states: list[State], start: State, actions: list[str], width: int, window: int = WINDOW) -> str:
    """One robot's path string: segments of ``window`` ticks, each its snapshot and coded actions."""
    out = []
    for t0 in range(0, len(actions), window):
        s = start if t0 == 0 else states[t0 - 1]
        row, col = divmod(s.cell, width)
        runs: list[list] = []
        for a in actions[t0 : t0 + window]:
            if runs and runs[-1][0] == a:
                runs[-1][1] += 1
            else:
                runs.append([a, 1])
        coded = ",".join(f"{a} {d}" for a, d in runs)
        out.append(f"[({t0},{row},{col},{s.ori},{s.counter}):({coded})]")
    return "".join(out)


def parse_path(text: str) -> list[tuple[int, int, int, int, int, list[str]]]:
    """Segments of a path string: ``(t, row, col, ori, counter, per-tick actions)``."""
    segments, at = [], 0
    for m in _SEGMENT.finditer(text):
        if m.start() != at:
            raise PathError(f"path text at character {at}: expected '[(t,row,col,ori,counter):(...)]'")
        at = m.end()
        actions = []
        for run in filter(None, (x.strip() for x in m.group(6).split(","))):
            a, _, d = run.partition(" ")
            if a not in ("F", "R", "C", "W") or not d.isdecimal():
                raise PathError(f"path segment at tick {m.group(1)}: bad action run {run!r}")
            actions += [a] * int(d)
        segments.append((*(int(m.group(k)) for k in range(1, 6)), actions))
    if at != len(text):
        raise PathError(f"path text at character {at}: expected '[(t,row,col,ori,counter):(...)]'")
    return segments


def check_paths(problem: LorrProblem, output: dict) -> list[list[State]]:
    """Replay every robot's ``actualPaths`` from its ``start``; each robot's states per tick.

    Raises :class:`PathError` at the first step off the map or into an obstacle, segment whose
    snapshot is not where the replay is, two robots on one cell or two robots swapping cells.
    """
    layout, k = problem.layout, output["agentMaxCounter"]
    paths = []
    for robot, (text, (row, col, ori)) in enumerate(zip(output["actualPaths"], output["start"], strict=True)):
        state = State(layout.cell(row, col), _ORIENTATION_NAMES.index(ori))
        states: list[State] = []
        for t0, r, c, o, counter, actions in parse_path(text):
            at = state if t0 == 0 else states[t0 - 1]
            if t0 != len(states) or (layout.cell(r, c), o, counter) != (at.cell, at.ori, at.counter):
                raise PathError(
                    f"robot {robot} tick {t0}: segment snapshot ({r},{c},{o},{counter}) is not its state"
                )
            states += replay(layout, at, actions, k, robot)
        paths.append(states)
    ticks = len(paths[0]) if paths else 0
    for t in range(ticks):
        here: dict[int, int] = {}
        for robot, states in enumerate(paths):
            cell = states[t].cell
            if cell in here:
                raise PathError(
                    f"tick {t}: robots {here[cell]} and {robot} on {where(*map(int, layout.rc(cell)))}"
                )
            here[cell] = robot
        before = {(paths[r][t - 1] if t else _start(layout, output, r)).cell: r for r in range(len(paths))}
        for robot, states in enumerate(paths):
            prev = paths[robot][t - 1].cell if t else _start(layout, output, robot).cell
            other = here.get(prev)
            if other is not None and other != robot and before.get(states[t].cell) == other:
                raise PathError(f"tick {t}: robots {robot} and {other} swap cells")
    return paths


def lorr_output(world, window: int = WINDOW) -> dict:
    """The LoRR output JSON of a played :class:`~agvsim.lorr_world.LorrWorld` (module docstring).

    ``plannerPaths`` are the same strings as ``actualPaths``: agvsim's actors choose one move at
    a time and every chosen move is what runs (a move the grid refuses is a wait in both).
    ``errors`` is empty for the same reason: the world never executes a colliding move.
    ``sumOfCost`` counts the robots' non-wait ticks.
    """
    problem: LorrProblem = world.problem
    layout = problem.layout
    starts = [State(cell, o) for cell, o in zip(problem.starts, world.start_orientation, strict=True)]
    paths, cost = [], 0
    for i, actions in enumerate(world.actions):
        states = replay(layout, starts[i], actions, problem.agent_counter, i)
        if states and states[-1].cell != int(world.pos[0, i]):
            raise PathError(
                f"robot {i}: recorded actions end at {states[-1].cell}, the world at {world.pos[0, i]}"
            )
        paths.append(compress(states, starts[i], actions, layout.width, window))
        cost += sum(a != "W" for a in actions)
    w = layout.width
    return {
        "actionModel": "MAPF_T",
        "version": "2026 LoRR",
        "teamSize": problem.team_size,
        "numTaskFinished": world.finished_tasks,
        "sumOfCost": cost,
        "makespan": int(world.t[0]),
        "numPlannerErrors": 0,
        "numScheduleErrors": 0,
        "numEntryTimeouts": 0,
        "agentMaxCounter": problem.agent_counter,
        "outputSegmentSize": window,
        "delayIntervals": world.delay_intervals,
        "start": [[s.cell // w, s.cell % w, _ORIENTATION_NAMES[s.ori]] for s in starts],
        "actualPaths": paths,
        "events": world.events,
        "tasks": [
            [tid, t, [x for cell in cells for x in divmod(cell, w)]] for tid, t, cells in world.all_tasks
        ],
        "plannerPaths": list(paths),
        "plannerTimes": [],
        "errors": [],
        "actualSchedule": [",".join(s) + ("," if s else "") for s in world.schedule],
        "plannerSchedule": [",".join(s) + ("," if s else "") for s in world.schedule],
        "scheduleErrors": [],
    }


def _start(layout: Layout, output: dict, robot: int) -> State:
    row, col, ori = output["start"][robot]
    return State(layout.cell(row, col), _ORIENTATION_NAMES.index(ori))


__all__ = ["WINDOW", "PathError", "State", "check_paths", "compress", "lorr_output", "parse_path", "replay"]
