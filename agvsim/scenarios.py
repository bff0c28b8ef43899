"""Disruption scenarios: seeded, timed events replayed identically in every world, and what they cost.

A scenario is a TOML file (``training/scenarios/*.toml``) of timed events, as arrays of tables::

    description = "AGV 1 breaks down mid-task"
    seed = 0           # draws the shelves of inserted tasks that name none
    window = 10        # steps of the rolling delivery rate that measures recovery

    [[fail_agv]]       # the grid world's fail_agv: the AGV stops for the episode, its task returns
    step = 6
    agv = 1

    [[insert_task]]    # count tasks join the queue; shelf = -1 draws each one from the seed
    step = 4
    count = 3
    shelf = -1
    kind = "outbound"  # or "inbound"
    io = -1            # -1: the nearest open point of the role

    [[set_io]]         # close (open = false) or reopen an I/O point
    step = 8
    io = 0
    open = false

**Timing is in steps**, in every world: an event at ``step = s`` is applied once ``s`` steps have
been taken (0: right after reset), before the actor chooses the next move. A step is one grid
step, and in physics one macro-step, so the same event meets the same decision in both worlds and
the grid world (which has no clock) can replay it; a time in seconds would fire between
different decisions in worlds whose moves take different times, and a comparison between worlds
would compare two different disruptions. Recovery is reported in steps and, where the world has
a clock, also in simulated seconds.

:class:`ScenarioHook` (an :class:`agvsim.episode.Hook`) applies the events through the worlds'
event methods only (``insert_task``, ``fail_agv``, ``set_io``), so any world that has them replays
the scenario, and reports per episode (:meth:`ScenarioHook.report`):

- ``tasks_lost``: tasks created but neither delivered nor queued nor held by an AGV (must be 0);
- ``tasks_returned``/``tasks_reassigned``: tasks an event took from an AGV, and those of them
  another AGV took on later in the episode;
- per disruption step ``s`` (all events at one step are one disruption), ``recovery_steps``: with
  ``W = min(window, s)`` and ``before`` the deliveries in steps ``(s - W, s]``, the smallest
  ``r >= W`` such that steps ``(s + r - W, s + r]`` deliver at least ``before``: the end of the
  first full window after the disruption that delivers at the pre-disruption rate (when nothing
  was delivered before it: the steps to the first delivery after it), None when the rate never
  returns within the episode (closing every output point for good never recovers);

Bad content is one :class:`ScenarioError` line naming the file, the line and the field, e.g.
``training/scenarios/x.toml: line 7: field 'fail_agv[0].agv' = 9: expected an AGV index in 0..2``.
"""

from __future__ import annotations

import json
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from .atomic import read_text
from .episode import Hook
from .tasks import INBOUND, OUTBOUND
from .typed import ConfigError, read, setting, show
from .worlds import deliveries, simulated_seconds

EVENT_KINDS = ("fail_agv", "insert_task", "set_io")
"""Scenario tables, named after the world event each applies."""


class ScenarioError(ConfigError):
    """A scenario file that cannot be used: one line naming the file, the line and the field."""


@dataclass(frozen=True)
class FailAGV:
    """At ``step``, AGV ``agv`` breaks down for the rest of the episode."""

    step: int = setting(ge=0)
    agv: int = setting(ge=0)


@dataclass(frozen=True)
class InsertTask:
    """At ``step``, ``count`` tasks join the queue (``shelf = -1``: each drawn from the scenario seed)."""

    step: int = setting(ge=0)
    count: int = setting(1, ge=1, le=10_000)
    shelf: int = setting(-1, ge=-1)
    kind: Literal["outbound", "inbound"] = "outbound"
    io: int = setting(-1, ge=-1)


@dataclass(frozen=True)
class SetIO:
    """At ``step``, I/O point ``io`` closes (``open = false``) or reopens."""

    step: int = setting(ge=0)
    io: int = setting(ge=0)
    open: bool = setting()


@dataclass(frozen=True)
class Scenario:
    """The content of a scenario file (see the module docstring)."""

    description: str = ""
    seed: int = setting(0, ge=0)
    window: int = setting(10, ge=1)
    fail_agv: tuple[FailAGV, ...] = ()
    insert_task: tuple[InsertTask, ...] = ()
    set_io: tuple[SetIO, ...] = ()

    def events(self) -> list[tuple[int, str, int, FailAGV | InsertTask | SetIO]]:
        """``(step, kind, index in its table, event)`` in the order they apply: by step, then
        failures, insertions and I/O changes, each in file order; a failure of an AGV that has
        already failed is left out (it changes nothing, so it is no disruption)."""
        out = [(e.step, kind, i, e) for kind in EVENT_KINDS for i, e in enumerate(getattr(self, kind))]
        out.sort(key=lambda item: (item[0], EVENT_KINDS.index(item[1]), item[2]))
        failed: set[int] = set()  # an AGV fails for the episode: failing it again is no event
        kept = []
        for item in out:
            if item[1] == "fail_agv":
                if item[3].agv in failed:
                    continue
                failed.add(item[3].agv)
            kept.append(item)
        return kept


class ScenarioFile:
    """A scenario read from ``path``, with its text kept to name the line of any bad field."""

    def __init__(self, path: str | Path, text: str, scenario: Scenario):
        self.path, self.text, self.scenario = str(path), text, scenario

    @property
    def name(self) -> str:
        """The file's stem (``agv-failure``)."""
        return Path(self.path).stem

    def error(self, field: str, value, expected: str) -> ScenarioError:
        """The error for ``field`` (``fail_agv[0].agv``) of this file, at the line that sets it."""
        where = f"{self.path}: line {field_line(self.text, field)}"
        return ScenarioError(f" = {show(value)}: expected {expected}", field=field, where=where)

    def check(self, world) -> None:
        """Raise :class:`ScenarioError` for an event ``world`` cannot take (index or time out of range)."""
        layout, n_agvs, steps = world.layout, world.n_agvs, world.config.max_steps
        n_io, n_shelves = len(layout.io_points), layout.n_shelves
        for step, kind, i, event in self.scenario.events():
            at = f"{kind}[{i}]"
            if step >= steps:
                raise self.error(
                    f"{at}.step", step, f"a step in 0..{steps - 1} (the episode's max_steps {steps})"
                )
            if isinstance(event, FailAGV) and event.agv >= n_agvs:
                raise self.error(f"{at}.agv", event.agv, f"an AGV index in 0..{n_agvs - 1}")
            if isinstance(event, InsertTask):
                if event.shelf >= n_shelves:
                    raise self.error(f"{at}.shelf", event.shelf, f"-1 or a shelf in 0..{n_shelves - 1}")
                output = event.kind == "outbound"
                role = "an output" if output else "an input"
                if event.io >= n_io or (event.io >= 0 and bool(layout.io_is_output[event.io]) != output):
                    raise self.error(f"{at}.io", event.io, f"-1 or {role} point of layout '{layout.name}'")
                if not (layout.io_is_output == output).any():
                    raise self.error(f"{at}.kind", event.kind, f"a kind with {role} point in the layout")
            if isinstance(event, SetIO) and event.io >= n_io:
                raise self.error(f"{at}.io", event.io, f"an I/O point in 0..{n_io - 1}")


def load(path: str | Path) -> ScenarioFile:
    """Read and check a scenario file; a bad one raises one :class:`ScenarioError` line."""
    path = Path(path)
    return loads(read_text(path, "scenario file", ScenarioError), path)


def loads(text: str, path: str | Path = "<scenario>") -> ScenarioFile:
    """:func:`load` on ``text`` (``path`` names it in errors)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        found = re.search(r"\(at line (\d+), column \d+\)$", str(err))
        line = f": line {found.group(1)}" if found else ""
        raise ScenarioError(f"{path}{line}: invalid TOML: {err}") from None
    except (ValueError, RecursionError) as err:  # a 4300-digit integer, or nesting too deep
        raise ScenarioError(f"{path}: invalid TOML: {err or 'nested too deeply'}") from None
    try:
        scenario = read(Scenario, data)
    except ConfigError as err:
        where = f"{path}: line {field_line(text, err.field or '')}"
        raise ScenarioError(err.message, field=err.field, where=where, lead=err.lead) from None
    return ScenarioFile(path, text, scenario)


def field_line(text: str, field: str) -> int:
    """The 1-based line of ``text`` that sets dotted ``field`` (``set_io[1].open``, ``seed``).

    tomllib gives no positions, so this scans the text: the ``[[table]]`` header of the item,
    then the key inside it; a key the item lacks points at its header, a table never written at
    line 1.
    """
    match = re.fullmatch(r"(\w+)(?:\[(\d+)\])?(?:\.(.+))?", field)
    if not match:
        return 1
    head, index, key = match.group(1), match.group(2), match.group(3)
    lines = text.splitlines()
    headers = [n for n, line in enumerate(lines) if re.match(r"\s*\[", line)]
    if index is None:  # a top-level key: before the first table
        end = headers[0] if headers else len(lines)
        return _key_line(lines, 0, end, head) or 1
    starts = [n for n in headers if re.match(rf"\s*\[\[\s*{re.escape(head)}\s*\]\]", lines[n])]
    if int(index) >= len(starts):
        return 1
    start = starts[int(index)]
    end = next((n for n in headers if n > start), len(lines))
    found = _key_line(lines, start + 1, end, key.split(".")[0].strip('"')) if key else None
    return found or start + 1


def _key_line(lines: list[str], start: int, end: int, key: str) -> int | None:
    pattern = re.compile(rf"\s*[\"']?{re.escape(key)}[\"']?\s*=")
    return next((n + 1 for n in range(start, end) if pattern.match(lines[n])), None)


# ---------------------------------------------------------------------- replaying
class ScenarioHook(Hook):
    """Applies a scenario's events in every episode of :func:`~agvsim.episode.run_episodes` and
    measures what they cost (module docstring). ``reports[k]`` is episode ``k``'s report.

    Args:
        scenario: A :class:`ScenarioFile` or the path of one.
    """

    def __init__(self, scenario: ScenarioFile | str | Path):
        self.file = scenario if isinstance(scenario, ScenarioFile) else load(scenario)
        self.scenario = self.file.scenario
        self._events = self.scenario.events()
        self.reports: dict[int, dict] = {}

    def on_reset(self, world, episodes: np.ndarray) -> None:
        self.file.check(world)
        n = world.n_envs
        self.episodes = episodes
        self._next = np.zeros(n, dtype=np.int64)  # first event not yet applied, per env
        self._done = [[int(d)] for d in world.task_counts()[1]]  # deliveries so far, after each step
        self._clock = [[_seconds(world, e)] for e in range(n)]
        self._returned: list[set[int]] = [set() for _ in range(n)]
        self._reassigned: list[set[int]] = [set() for _ in range(n)]
        self._applied: list[list[dict]] = [[] for _ in range(n)]
        # Inserted tasks that name no shelf draw it from (scenario seed, episode): the same shelves
        # in every world and batch size.
        self._shelves = [
            np.random.default_rng([self.scenario.seed, int(k)]).integers(
                0, world.layout.n_shelves, sum(e.count for e in self.scenario.insert_task)
            )
            for k in episodes
        ]
        self._apply(world, np.ones(n, dtype=bool))

    def on_step(self, world, actions, result, running) -> None:
        delivered = deliveries(result, running).sum(axis=1)
        for e in np.flatnonzero(running).tolist():
            self._done[e].append(self._done[e][-1] + int(delivered[e]))
            self._clock[e].append(_seconds(world, e))
            held = set(world.task["task_id"][e][world.task["task_id"][e] >= 0].tolist())
            self._reassigned[e] |= self._returned[e] & held
        self._apply(world, running & ~world.ended)

    def _apply(self, world, envs: np.ndarray) -> None:
        """Apply every due event in the envs of mask ``envs``."""
        for e in np.flatnonzero(envs).tolist():
            t = int(world.t[e])
            while self._next[e] < len(self._events) and self._events[self._next[e]][0] <= t:
                step, kind, i, event = self._events[self._next[e]]
                self._next[e] += 1
                before = world.task["task_id"][e].copy()
                self._fire(world, e, kind, i, event)
                after = world.task["task_id"][e]
                self._returned[e] |= set(before[(before >= 0) & (after != before)].tolist())
                self._applied[e].append({"step": step, "kind": kind, "index": i})

    def _fire(self, world, env: int, kind: str, i: int, event) -> None:
        if kind == "fail_agv":
            world.fail_agv(env, event.agv)
        elif kind == "set_io":
            world.set_io(env, event.io, event.open)
        else:
            first = sum(e.count for e in self.scenario.insert_task[:i])
            drawn = self._shelves[env][first : first + event.count].tolist()
            code = OUTBOUND if event.kind == "outbound" else INBOUND
            for shelf in drawn if event.shelf < 0 else [event.shelf] * event.count:
                world.insert_task(env, int(shelf), kind=code, io=event.io)

    def on_end(self, world, env: int, episode: int, metrics: dict[str, float]) -> None:
        books = world.task_accounting(env)
        done = np.array(self._done[env])
        seconds = self._clock[env]
        recovery = []
        for step in sorted({a["step"] for a in self._applied[env]}):  # not those after the end
            steps = recovery_steps(done, step, self.scenario.window)
            secs = None
            if steps is not None and seconds[0] is not None:
                secs = seconds[step + steps] - seconds[step]
            kinds = sorted({a["kind"] for a in self._applied[env] if a["step"] == step})
            recovery.append({"step": step, "events": kinds, "recovery_steps": steps, "recovery_s": secs})
        self.reports[episode] = {
            "episode": episode,
            "scenario": self.file.name,
            "applied": self._applied[env],
            "tasks_created": books["created"],
            "tasks_done": books["done"],
            "tasks_queued": books["queued"],
            "tasks_in_progress": books["in_progress"],
            "tasks_lost": books["created"] - books["queued"] - books["in_progress"] - books["done"],
            "tasks_returned": len(self._returned[env]),
            "tasks_reassigned": len(self._reassigned[env]),
            "recovery": recovery,
        }

    def report(self) -> list[dict]:
        """Every finished episode's report, in episode order."""
        return [self.reports[k] for k in sorted(self.reports)]

    def to_json(self) -> str:
        """:meth:`report` as canonical JSON (sorted keys): the same scenario and seeds, the same bytes."""
        return json.dumps(self.report(), sort_keys=True)


def recovery_steps(done: np.ndarray, step: int, window: int) -> int | None:
    """Steps after ``step`` until the rolling delivery rate is back (module docstring).

    Args:
        done: ``[T + 1]`` deliveries so far after reset and after every step.
        step: The disruption's step.
        window: The scenario's rolling window, steps.
    """
    w = min(window, step)
    before = done[step] - done[step - w] if w else 0
    if before == 0:  # no rate before to return to: recovered at the first delivery after it
        w, before = 1, 1
    for r in range(w, len(done) - step):
        if done[step + r] - done[step + r - w] >= before:
            return r
    return None


def _seconds(world, env: int) -> float | None:
    now = simulated_seconds(world)
    return None if now is None else float(now[env])


__all__ = [
    "EVENT_KINDS",
    "FailAGV",
    "InsertTask",
    "Scenario",
    "ScenarioError",
    "ScenarioFile",
    "ScenarioHook",
    "SetIO",
    "field_line",
    "load",
    "loads",
    "recovery_steps",
]
