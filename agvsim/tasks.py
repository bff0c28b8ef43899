"""Transport tasks: what the AGVs are asked to carry, where and when.

The paper's warehouse serves two kinds of task. An *outbound* task sends an AGV to the pick cell
of a shelf, then to an output point (and afterwards to a parking cell); an *inbound* task goes
the other way, from an input point to a shelf. Tasks arrive in batches, so every task carries a
release step before which it cannot be assigned.

Tasks are generated for many environments at once as ``[n_envs, Q]`` arrays (no Python loop over
envs or tasks), from a seeded :class:`numpy.random.Generator` that the caller owns, so a seed
reproduces an episode exactly. Shelf popularity follows a stream model (uniform, Zipf or ABC
classes), or the whole stream is replayed from an order log in CSV.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .layout import Layout
from .typed import ConfigError, check, non_empty, setting

OUTBOUND, INBOUND = 0, 1
"""Task kinds as stored in :attr:`TaskBatch.kind`."""

_KINDS = {"outbound": OUTBOUND, "inbound": INBOUND}
_SHARES = "three numbers > 0 summing to 1"
_MAX_RELEASE = 2**31 - 1


def _sums_to_one(shares: tuple[float, ...]) -> bool:
    return abs(sum(shares) - 1.0) <= 1e-6


class TaskError(ConfigError):
    """A task config or task file that cannot be used; the message names the field or line and column.

    A :class:`~agvsim.typed.ConfigError` (so a ``ValueError``): an order log configures the task
    stream as much as :class:`TaskConfig` does, and callers catch both alike.
    """


@dataclass(frozen=True)
class TaskConfig:
    """How tasks are generated; every field is checked by :meth:`validate`."""

    stream: Literal["uniform", "zipf", "abc"] = "uniform"
    """Shelf popularity: ``uniform``, ``zipf`` (power law over rank) or ``abc`` (three classes)."""
    n_tasks: int | None = setting(None, ge=1)
    """Tasks per env per episode; ``None`` gives one per AGV (the paper's single batch)."""
    batch_size: int | None = setting(None, ge=1)
    """Tasks released together; ``None`` releases all of them at step 0."""
    batch_interval: int = setting(10, ge=0)
    """Steps between two batch releases."""
    inbound_fraction: float = setting(0.0, ge=0, le=1)
    """Share of inbound tasks (input point -> shelf); above 0 the layout needs an input point."""
    zipf_exponent: float = setting(1.0, gt=0)
    """Exponent ``s`` of the ``zipf`` stream: popularity is proportional to ``1 / rank**s``."""
    abc_shelf_shares: tuple[float, float, float] = setting(
        (0.2, 0.3, 0.5), gt=0, test=_sums_to_one, says=_SHARES
    )
    """Share of shelves in classes A, B and C of the ``abc`` stream (A = nearest the outputs)."""
    abc_demand_shares: tuple[float, float, float] = setting(
        (0.8, 0.15, 0.05), gt=0, test=_sums_to_one, says=_SHARES
    )
    """Share of orders that go to classes A, B and C of the ``abc`` stream."""
    csv: str | None = setting(None, test=non_empty, says="the path of an order log")
    """Path of an order log (see :func:`load_task_csv`); replaces the generator when given."""
    assignment: Literal["random", "nearest"] = "random"
    """Which idle AGV gets a released task: ``random`` or ``nearest`` (applied by the world)."""

    def validate(self) -> None:
        """Raise :class:`TaskError` naming the first field that cannot generate tasks."""
        check(self, error=TaskError)


@dataclass
class TaskBatch:
    """Tasks of ``n_envs`` environments, padded to the same length ``Q`` (arrays ``[n_envs, Q]``).

    Padding entries have ``valid`` False (and ``kind`` OUTBOUND, ``shelf`` 0, ``io`` -1,
    ``release`` 0); consumers must mask with ``valid`` before using any other field.
    """

    kind: np.ndarray
    """int8 :data:`OUTBOUND` or :data:`INBOUND`."""
    shelf: np.ndarray
    """int64 shelf id (index into ``layout.shelf_cells``)."""
    io: np.ndarray
    """int64 index into ``layout.io_points``, or -1: the nearest open point of the right role,
    chosen by the world when the AGV heads there (points may open and close meanwhile)."""
    release: np.ndarray
    """int64 step at which the task becomes available."""
    valid: np.ndarray
    """bool, False for padding."""

    def __post_init__(self) -> None:
        self.kind = np.asarray(self.kind, dtype=np.int8)
        self.shelf = np.asarray(self.shelf, dtype=np.int64)
        self.io = np.asarray(self.io, dtype=np.int64)
        self.release = np.asarray(self.release, dtype=np.int64)
        self.valid = np.asarray(self.valid, dtype=bool)
        shapes = {a.shape for a in (self.kind, self.shelf, self.io, self.release, self.valid)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 2:
            raise TaskError(f"TaskBatch arrays must share one [n_envs, Q] shape, got {sorted(shapes)}")

    @classmethod
    def empty(cls, n_envs: int, capacity: int) -> TaskBatch:
        """All-padding batch, the starting point for concatenation and padding."""
        shape = (n_envs, capacity)
        return cls(
            kind=np.full(shape, OUTBOUND, dtype=np.int8),
            shelf=np.zeros(shape, dtype=np.int64),
            io=np.full(shape, -1, dtype=np.int64),
            release=np.zeros(shape, dtype=np.int64),
            valid=np.zeros(shape, dtype=bool),
        )

    @property
    def n_envs(self) -> int:
        return self.kind.shape[0]

    @property
    def capacity(self) -> int:
        """Padded number of tasks per env (``Q``)."""
        return self.kind.shape[1]

    def waypoints(self, layout: Layout) -> tuple[np.ndarray, np.ndarray]:
        """First and second target cell of every task, as ``[n_envs, Q]`` flat cells.

        Outbound tasks go (pick cell, I/O cell), inbound ones (I/O cell, pick cell). An I/O leg
        with ``io == -1`` is left as -1 for the world to resolve to the nearest open point when
        the AGV gets there; padding is -1 in both legs.
        """
        pick = layout.pick_cell[np.clip(self.shelf, 0, layout.n_shelves - 1)]
        io_cell = np.where(self.io >= 0, layout.io_cells[np.clip(self.io, 0, None)], -1)
        inbound = self.kind == INBOUND
        first = np.where(inbound, io_cell, pick)
        second = np.where(inbound, pick, io_cell)
        first[~self.valid] = -1
        second[~self.valid] = -1
        return first, second


# ---------------------------------------------------------------------- popularity
def shelf_rank(layout: Layout) -> np.ndarray:
    """Shelf ids ordered fast movers first: by path distance from the pick cell to the nearest output.

    ABC slotting in real warehouses puts the most demanded goods closest to dispatch, so rank 1
    is the shelf whose pick cell is fewest moves from any output point (closed points count:
    slotting is physical, openings change at run time). Ties break by shelf id, so the order is
    deterministic. A layout without output points ranks by distance to any I/O point.
    """
    targets = layout.io_cells[layout.io_is_output]
    if len(targets) == 0:
        targets = layout.io_cells
    dist = layout.distances_to(targets)[:, layout.pick_cell].min(axis=0)
    return np.lexsort((np.arange(layout.n_shelves), dist))


def shelf_popularity(layout: Layout, cfg: TaskConfig) -> np.ndarray:
    """``[n_shelves]`` probability that a task goes to each shelf (sums to 1, no randomness).

    ``uniform`` is flat; ``zipf`` gives the shelf of rank ``k`` (see :func:`shelf_rank`) weight
    ``1 / k**zipf_exponent``; ``abc`` splits the ranked shelves into classes A, B, C by
    ``abc_shelf_shares`` (rounded cumulatively) and spreads each class's demand share evenly
    over its shelves. If rounding empties a class (tiny layouts), its demand goes to the other
    classes in proportion.
    """
    cfg.validate()
    n = layout.n_shelves
    if cfg.stream == "uniform":
        return np.full(n, 1.0 / n)
    if cfg.stream == "zipf":
        by_rank = 1.0 / np.arange(1, n + 1, dtype=np.float64) ** cfg.zipf_exponent
    else:
        counts = np.diff(_abc_bounds(n, cfg), prepend=0)
        demand = np.asarray(cfg.abc_demand_shares, dtype=np.float64) * (counts > 0)
        per_shelf = np.divide(demand, counts, out=np.zeros(3), where=counts > 0)
        by_rank = np.repeat(per_shelf, counts)
    p = np.empty(n, dtype=np.float64)
    p[shelf_rank(layout)] = by_rank / by_rank.sum()
    return p


def abc_class(layout: Layout, cfg: TaskConfig) -> np.ndarray:
    """``[n_shelves]`` ABC class of each shelf (0 = A, 1 = B, 2 = C), as :func:`shelf_popularity` uses."""
    cfg.validate()
    n = layout.n_shelves
    cls = np.empty(n, dtype=np.int64)
    cls[shelf_rank(layout)] = np.searchsorted(_abc_bounds(n, cfg), np.arange(n), side="right")
    return cls


# ---------------------------------------------------------------------- generation
class TaskGenerator:
    """Draws episodes of tasks for one layout, config and fleet; checks and caches everything once.

    Draws ``cfg.n_tasks`` (default ``n_agvs``) tasks per env: shelves iid from
    :func:`shelf_popularity`, kinds inbound with probability ``inbound_fraction``, I/O point
    left to the world (``io == -1``), and release ``(i // batch_size) * batch_interval`` for the
    ``i``-th task. With ``cfg.csv`` the order log is loaded once and repeated for every env
    (the generator settings are then ignored); with ``max_steps`` its releases must fall inside
    the episode. Only the ``rng`` passed in is used, so a seed reproduces the tasks.
    """

    def __init__(self, layout: Layout, cfg: TaskConfig, n_agvs: int, max_steps: int | None = None):
        cfg.validate()
        self.layout, self.cfg = layout, cfg
        self.csv_batch = load_task_csv(cfg.csv, layout, max_steps) if cfg.csv is not None else None
        if self.csv_batch is not None:
            return
        if not _is_int(n_agvs) or n_agvs < 1:
            raise TaskError(f"n_agvs must be an integer >= 1, got {n_agvs!r}")
        roles = {p.role for p in layout.io_points}
        if cfg.inbound_fraction > 0 and "input" not in roles:
            raise TaskError(
                f"task field 'inbound_fraction' is {cfg.inbound_fraction} but layout '{layout.name}' "
                "has no input point"
            )
        if cfg.inbound_fraction < 1 and "output" not in roles:
            raise TaskError(
                f"task field 'inbound_fraction' is {cfg.inbound_fraction} (outbound tasks) but layout "
                f"'{layout.name}' has no output point"
            )
        self.n = cfg.n_tasks or n_agvs
        self.cdf = np.cumsum(shelf_popularity(layout, cfg))
        index = np.arange(self.n, dtype=np.int64)
        self.release = (
            (index // cfg.batch_size) * cfg.batch_interval if cfg.batch_size else np.zeros(self.n, np.int64)
        )

    def sample(self, n_envs: int, rng: np.random.Generator) -> TaskBatch:
        """One episode of tasks for each of ``n_envs`` envs."""
        if not _is_int(n_envs) or n_envs < 1:
            raise TaskError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        if self.csv_batch is not None:
            return TaskBatch(*(np.repeat(a, n_envs, axis=0) for a in _fields(self.csv_batch)))
        shape = (n_envs, self.n)
        shelf = np.searchsorted(self.cdf, rng.random(shape) * self.cdf[-1], side="right")
        shelf = np.minimum(shelf, self.layout.n_shelves - 1)  # guards against u * cdf[-1] == cdf[-1]
        kind = np.where(rng.random(shape) < self.cfg.inbound_fraction, INBOUND, OUTBOUND)
        return TaskBatch(
            kind=kind,
            shelf=shelf,
            io=np.full(shape, -1),
            release=np.broadcast_to(self.release, shape).copy(),
            valid=np.ones(shape, dtype=bool),
        )


def generate_tasks(
    layout: Layout, cfg: TaskConfig, n_agvs: int, n_envs: int, rng: np.random.Generator
) -> TaskBatch:
    """One episode of tasks for each of ``n_envs`` envs (see :class:`TaskGenerator`)."""
    return TaskGenerator(layout, cfg, n_agvs).sample(n_envs, rng)


def concat(batches: list[TaskBatch]) -> TaskBatch:
    """Stack batches along envs, padding every env to the longest one (padding has ``valid`` False)."""
    if not batches:
        raise TaskError("concat needs at least one TaskBatch")
    out = TaskBatch.empty(sum(b.n_envs for b in batches), max(b.capacity for b in batches))
    start = 0
    for b in batches:
        for dst, src in zip(_fields(out), _fields(b), strict=True):
            dst[start : start + b.n_envs, : b.capacity] = src
        start += b.n_envs
    return out


# ---------------------------------------------------------------------- CSV order logs
def load_task_csv(path: str | os.PathLike, layout: Layout, max_steps: int | None = None) -> TaskBatch:
    """Tasks from an order log, as a batch of one env, sorted (stably) by release.

    The CSV has a header row (names are case- and space-insensitive; unknown columns such as
    order ids are ignored, so real logs load as they are) and one task per row:

    - ``release`` (required): integer step (0 to 2**31 - 1, and below ``max_steps`` when given:
      a task released once the episode is over could never be taken) at which it becomes available;
    - ``kind``: ``outbound`` (default when the column or value is empty) or ``inbound``;
    - the shelf, either ``shelf`` (id, index into ``layout.shelf_cells``) or ``shelf_row`` and
      ``shelf_col`` (a shelf cell);
    - optionally the I/O point, either ``io`` (index into ``layout.io_points``) or ``io_row`` and
      ``io_col`` (an I/O cell); it must be an output for outbound and an input for inbound
      tasks. Left out or empty, the world picks the nearest open point of the right role.

    Blank lines are skipped. Errors name the file, the line (the header is line 1) and the
    column, because order logs are written by hand or by other tools and must be fixable.
    """
    name = os.fspath(path)
    try:
        with open(name, newline="", encoding="utf-8-sig") as fh:
            records = [(n, row) for n, row in _records(csv.reader(fh)) if any(v.strip() for v in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise TaskError(f"{name}: cannot read task file: {err}") from None
    parser = _TaskCsv(name, layout, records, max_steps)
    tasks = np.array([parser.task(line, row) for line, row in records[1:]], dtype=np.int64).T[:, None]
    order = np.argsort(tasks[3, 0], kind="stable")
    kind, shelf, io, release = tasks[:, :, order]
    return TaskBatch(kind, shelf, io, release, np.ones_like(kind, dtype=bool))


class _TaskCsv:
    """Header checks and per-row parsing of :func:`load_task_csv`, with located errors."""

    def __init__(
        self, name: str, layout: Layout, records: list[tuple[int, list[str]]], max_steps: int | None = None
    ):
        self.name, self.layout, self.max_steps = name, layout, max_steps
        if not records:
            raise self.fail(1, "release", "file is empty; expected a header with 'release' and 'shelf'")
        line, header = records[0]
        self.cols = {h.strip().lower(): i for i, h in reversed(list(enumerate(header)))}
        found = ", ".join(repr(h) for h in self.cols)
        has = self.cols.__contains__
        if not has("release"):
            raise self.fail(line, "release", f"missing required column (columns found: {found})")
        self.shelf_by_id = has("shelf")
        if self.shelf_by_id and (has("shelf_row") or has("shelf_col")):
            raise self.fail(line, "shelf", "give either 'shelf' or 'shelf_row','shelf_col', not both")
        if not self.shelf_by_id and not (has("shelf_row") or has("shelf_col")):
            raise self.fail(line, "shelf", f"missing required column, or 'shelf_row','shelf_col' ({found})")
        self.io_by_rc = has("io_row") or has("io_col")
        if self.io_by_rc and has("io"):
            raise self.fail(line, "io", "give either 'io' or 'io_row','io_col', not both")
        pairs = [("shelf_row", "shelf_col")] * (not self.shelf_by_id) + [("io_row", "io_col")] * self.io_by_rc
        for first, second in pairs:
            for col, other in ((first, second), (second, first)):
                if not has(col):
                    raise self.fail(line, col, f"missing column, needed with '{other}'")
        if len(records) == 1:
            raise self.fail(line + 1, "release", "no task rows after the header")
        self.shelf_of_cell = np.full(layout.n_cells, -1, dtype=np.int64)
        self.shelf_of_cell[layout.shelf_cells] = np.arange(layout.n_shelves)
        self.io_of_cell = np.full(layout.n_cells, -1, dtype=np.int64)
        self.io_of_cell[layout.io_cells] = np.arange(len(layout.io_points))
        self.roles = {p.role for p in layout.io_points}

    def fail(self, line: int, column: str | tuple[str, str], message: str) -> TaskError:
        cols = f"column '{column}'" if isinstance(column, str) else "columns '{}', '{}'".format(*column)
        return TaskError(f"{self.name}: line {line}, {cols}: {message}")

    def task(self, line: int, row: list[str]) -> tuple[int, int, int, int]:
        """``(kind, shelf, io, release)`` of one data row."""
        layout = self.layout

        def get(col: str) -> str:
            i = self.cols.get(col)
            return row[i].strip() if i is not None and i < len(row) else ""

        def integer(col: str) -> int:
            text = get(col)
            if not text:
                raise self.fail(line, col, "missing value")
            try:
                return int(text)
            except ValueError:
                raise self.fail(line, col, f"expected an integer, got {text!r}") from None

        def lookup(pair: tuple[str, str], table) -> int:
            r, c = integer(pair[0]), integer(pair[1])
            inside = 0 <= r < layout.height and 0 <= c < layout.width
            return int(table[layout.cell(r, c)]) if inside else -1

        release = integer("release")
        if release < 0:
            raise self.fail(line, "release", f"must be >= 0, got {release}")
        if release > _MAX_RELEASE:  # steps are int64 arrays; no episode is anywhere near this long
            raise self.fail(line, "release", f"must be at most {_MAX_RELEASE}, got {release}")
        if self.max_steps is not None and release >= self.max_steps:
            raise self.fail(
                line,
                "release",
                f"{release} is past the episode's last step (max_steps = {self.max_steps}: "
                f"releases 0 to {self.max_steps - 1})",
            )
        kind_text = get("kind").lower() or "outbound"
        if kind_text not in _KINDS:
            raise self.fail(line, "kind", f"unknown kind {get('kind')!r}; use 'outbound' or 'inbound'")
        kind = _KINDS[kind_text]
        role = "input" if kind == INBOUND else "output"
        if role not in self.roles:
            raise self.fail(line, "kind", f"{kind_text} task, but layout '{layout.name}' has no {role} point")

        if self.shelf_by_id:
            shelf = integer("shelf")
            if not 0 <= shelf < layout.n_shelves:
                raise self.fail(line, "shelf", f"shelf id {shelf} out of range 0..{layout.n_shelves - 1}")
        else:
            shelf = lookup(("shelf_row", "shelf_col"), self.shelf_of_cell)
            if shelf < 0:
                r, c = get("shelf_row"), get("shelf_col")
                raise self.fail(line, ("shelf_row", "shelf_col"), f"(row {r}, col {c}) is not a shelf")

        io, io_col = -1, ("io_row", "io_col") if self.io_by_rc else "io"
        if self.io_by_rc and (get("io_row") or get("io_col")):
            io = lookup(io_col, self.io_of_cell)
            if io < 0:
                r, c = get("io_row"), get("io_col")
                raise self.fail(line, io_col, f"(row {r}, col {c}) is not an I/O point")
        elif not self.io_by_rc and get("io"):
            io = integer("io")
            if not 0 <= io < len(layout.io_points):
                raise self.fail(line, "io", f"I/O point {io} out of range 0..{len(layout.io_points) - 1}")
        if io >= 0 and layout.io_points[io].role != role:
            p = layout.io_points[io]
            raise self.fail(
                line,
                io_col,
                f"{kind_text} task needs an {role} point; I/O point {io} at "
                f"(row {p.row}, col {p.col}) is an {p.role}",
            )
        return kind, shelf, io, release


# ---------------------------------------------------------------------- helpers
def _records(reader):
    """``(line, row)`` for each CSV record; ``line`` is where the record starts (1-based)."""
    start = 1
    for row in reader:
        yield start, row
        start = reader.line_num + 1


def _abc_bounds(n: int, cfg: TaskConfig) -> np.ndarray:
    """End rank (exclusive) of classes A, B, C: shelf shares rounded cumulatively, so counts sum to n."""
    bounds = np.rint(np.cumsum(cfg.abc_shelf_shares) * n).astype(np.int64)
    bounds[-1] = n
    return bounds


def _fields(batch: TaskBatch) -> tuple[np.ndarray, ...]:
    return batch.kind, batch.shelf, batch.io, batch.release, batch.valid


def _is_int(value) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)
