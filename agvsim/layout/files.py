"""Layouts to and from files: TOML/JSON layout files and MovingAI ``.map`` benchmark maps.

A layout file holds either ASCII ``rows`` (plus optional one-way ``h_flow``/``v_flow``), which is
exactly what :meth:`Layout.to_dict` writes, or the fields of a procedural
:class:`~agvsim.layout.WarehouseConfig` (at the top level or in a ``[warehouse]`` table). Every
route ends in the one :class:`Layout` constructor, so files get the same validation as presets.
Every error is a :class:`LayoutError` whose message starts with the file (or ``source``) and names
the field, line or cell, because a user editing a file by hand needs to know where to look.
"""

from __future__ import annotations

import hashlib
import json
import os
import tomllib
from pathlib import Path

import numpy as np

from .. import tomlio
from ..atomic import write_text_atomic
from ..typed import one_line, show, show_key
from .errors import LayoutError
from .layout import Layout
from .limits import check_size
from .warehouse import PRESETS, config_from_dict

#: Suffixes :func:`load_layout` reads (``.map`` is MovingAI) and :func:`save_layout` writes.
LOAD_SUFFIXES = (".toml", ".json", ".map")
SAVE_SUFFIXES = (".toml", ".json")

_ASCII_KEYS = ("name", "rows", "h_flow", "v_flow")
_MOVINGAI_PASSABLE = frozenset(".GS")  # MovingAI 'S' is swamp: passable, unlike our shelf 'S'
_MOVINGAI_OBSTACLE = frozenset("@OTW")
#: League of Robot Runners map characters that are work stations, as I/O cells: emitters take
#: deliveries (output points), service points hand out pick-ups (input points).
LORR_POINTS = {"E": "O", "S": "I"}


def layout_sha256(layout: Layout) -> str:
    """sha256 of the layout's data as canonical JSON (sorted keys, no spaces): its identity."""
    text = json.dumps(layout.to_dict(), sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(text.encode()).hexdigest()


def layout_record(layout: Layout) -> dict:
    """What a file that carries its warehouse (a checkpoint, a trace) stores of it: the data that
    rebuilds it and its hash."""
    return {"data": layout.to_dict(), "sha256": layout_sha256(layout)}


def layout_from_record(record, source: str) -> Layout:
    """The layout a :func:`layout_record` holds, checked against its hash; a one-line
    :class:`LayoutError` starting with ``source`` otherwise."""
    if (
        not isinstance(record, dict)
        or not isinstance(record.get("data"), dict)
        or not isinstance(record.get("sha256"), str)
    ):
        raise LayoutError(f"{source}: an embedded layout needs 'data' and 'sha256'")
    layout = layout_from_dict(record["data"], source=source)
    if layout_sha256(layout) != record["sha256"]:
        raise LayoutError(f"{source}: embedded layout does not match its sha256 (damaged or edited)")
    return layout


def layout_from_dict(data: dict, source: str = "layout") -> Layout:
    """Build a layout from plain data (a parsed TOML/JSON file); ``source`` prefixes every error.

    Plain data is untyped, so types are checked here, at the file boundary, where a message can
    still name the field (warehouse fields by the typed reader of :mod:`agvsim.typed`); deeper
    code would fail with a bare ``TypeError`` instead.
    """
    if not isinstance(data, dict):
        raise LayoutError(f"{source}: expected a table of layout fields, got {type(data).__name__}")
    if not data:
        raise LayoutError(
            f"{source}: empty layout; give 'rows' (ASCII) or warehouse fields such as 'group_rows'"
        )
    try:
        if "rows" in data:
            unknown = sorted(set(data) - set(_ASCII_KEYS))
            if unknown:
                raise LayoutError(
                    f"{source}: unknown field '{show_key(unknown[0])}' in an ASCII layout"
                    f" (known: {', '.join(_ASCII_KEYS)})"
                )
            name = data.get("name", "custom")
            _expect(isinstance(name, str), source, "name", "a string", name)
            for key in ("rows", "h_flow", "v_flow"):
                value = data.get(key)
                if value is None and key != "rows":
                    continue  # flows are optional; null (JSON) means two-way
                ok = isinstance(value, list) and bool(value) and all(isinstance(s, str) for s in value)
                _expect(ok, source, key, "a non-empty list of strings", value)
            return Layout(data["rows"], name=name, h_flow=data.get("h_flow"), v_flow=data.get("v_flow"))
        if "warehouse" in data:
            table = data["warehouse"]
            _expect(isinstance(table, dict), source, "warehouse", "a table", table)
            extra = sorted(set(data) - {"warehouse", "name"})
            if extra:
                raise LayoutError(
                    f"{source}: unknown field '{show_key(extra[0])}' next to the [warehouse] table"
                )
            if "name" in data and "name" in table:
                raise LayoutError(f"{source}: 'name' given both at the top level and in [warehouse]")
            data = {**({"name": data["name"]} if "name" in data else {}), **table}
        return Layout.from_config(config_from_dict(data, source))
    except LayoutError as err:  # one line, even when it quotes a layout name with a line break
        message = one_line(str(err))
        raise LayoutError(message if message.startswith(source) else f"{source}: {message}") from None


def load_layout(path: str | os.PathLike) -> Layout:
    """Read a layout file, choosing the format by suffix: ``.toml``, ``.json`` or MovingAI ``.map``."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in LOAD_SUFFIXES:
        raise LayoutError(
            f"{path}: unsupported layout file suffix {path.suffix!r} (use {', '.join(LOAD_SUFFIXES)})"
        )
    if suffix == ".map":
        return load_movingai(path)
    text = _read_text(path)
    if suffix == ".toml":
        try:
            data = tomllib.loads(text)
        except ValueError as err:  # TOMLDecodeError ends "(at line L, column C)"; or a 4300-digit integer
            raise LayoutError(f"{path}: invalid TOML: {err}") from None
        except RecursionError:
            raise LayoutError(f"{path}: invalid TOML: nested too deeply") from None
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise LayoutError(f"{path}:{err.lineno}:{err.colno}: invalid JSON: {err.msg}") from None
        except ValueError as err:  # an integer beyond Python's 4300-digit limit
            raise LayoutError(f"{path}: invalid JSON: {err}") from None
        except RecursionError:
            raise LayoutError(f"{path}: invalid JSON: nested too deeply") from None
    if isinstance(data, dict) and "mapFile" in data:  # a League of Robot Runners problem: its map
        return _lorr_map(path, data["mapFile"])
    return layout_from_dict(data, source=str(path))


def save_layout(layout: Layout, path: str | os.PathLike) -> Path:
    """Write ``layout.to_dict()`` as TOML or JSON (by suffix) and return the path.

    The write is atomic (temp file in the same directory, fsync, ``os.replace``), so a crash or a
    full disk leaves either the old file or the new one, never a half-written layout that a
    later run would fail to parse.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SAVE_SUFFIXES:
        raise LayoutError(f"{path}: cannot save a layout as {path.suffix!r} (use {', '.join(SAVE_SUFFIXES)})")
    data = layout.to_dict()
    text = tomlio.dumps(data) if suffix == ".toml" else json.dumps(data, indent=2, ensure_ascii=False) + "\n"
    return write_text_atomic(path, text)


def load_movingai(
    path: str | os.PathLike, name: str | None = None, points: dict[str, str] | None = None
) -> Layout:
    """Read a MovingAI benchmark ``.map`` as a warehouse, so planners can run on standard maps.

    Obstacles that touch a passable cell become shelves (they can be picked from), the rest
    walls; an open output point goes on the passable cell nearest each map corner (Manhattan,
    ties row-major; corners sharing a cell get one point). ``name`` defaults to the file stem.
    ``points`` maps further passable characters to I/O cells (``"O"`` or ``"I"``), for maps that
    mark their own work stations (League of Robot Runners ``E``/``S``); when the map has any, they
    replace the corner points.
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    points = points or {}
    passable_chars = _MOVINGAI_PASSABLE | frozenset(points)
    header = [("type", "type <name>"), ("height", "height <int>"), ("width", "width <int>")]
    values: dict[str, int] = {}
    for i, (key, expected) in enumerate(header):
        words = lines[i].split() if i < len(lines) else []
        ok = (
            len(words) == 2
            and words[0] == key
            and (key == "type" or (words[1].isdecimal() and int(words[1]) > 0))
        )
        if not ok:
            raise LayoutError(f"{path} line {i + 1}: expected '{expected}', got {_quote(lines, i)}")
        if key != "type":
            values[key] = int(words[1])
    if len(lines) < 4 or lines[3].strip() != "map":
        raise LayoutError(f"{path} line 4: expected 'map', got {_quote(lines, 3)}")
    height, width = values["height"], values["width"]
    check_size(height, width, f"{path} lines 2-3: height {height} and width {width}")
    body = lines[4:]
    while body and not body[-1].strip():
        body.pop()  # trailing blank lines are harmless
    if len(body) != height:
        raise LayoutError(
            f"{path}: header says height {height} but {len(body)} map lines follow 'map' (line 4)"
        )
    for r, line in enumerate(body):
        if len(line) != width:
            raise LayoutError(f"{path} line {r + 5}: expected {width} characters (width), got {len(line)}")
        for c, ch in enumerate(line):
            if ch not in passable_chars and ch not in _MOVINGAI_OBSTACLE:
                raise LayoutError(
                    f"{path} line {r + 5} column {c + 1}: unknown MovingAI character {ch!r} "
                    f"(passable: {' '.join(sorted(passable_chars))}; obstacles: @ O T W)"
                )
    chars = np.array([list(line) for line in body])
    passable = np.isin(chars, list(passable_chars))
    padded = np.pad(passable, 1)
    touches = padded[:-2, 1:-1] | padded[2:, 1:-1] | padded[1:-1, :-2] | padded[1:-1, 2:]
    grid = np.where(passable, ".", np.where(touches, "S", "#"))
    for ch, point in points.items():
        grid[chars == ch] = point
    free = np.flatnonzero(passable)
    if len(free) and not np.isin(chars, list(points)).any():
        fr, fc = np.divmod(free, width)
        for cr, cc in ((0, 0), (0, width - 1), (height - 1, 0), (height - 1, width - 1)):
            best = free[np.argmin(np.abs(fr - cr) + np.abs(fc - cc))]  # argmin: first = row-major
            grid.flat[best] = "O"
    rows = ["".join(row) for row in grid]
    try:
        return Layout(rows, name=path.stem if name is None else name)
    except LayoutError as err:
        raise LayoutError(f"{path}: {one_line(str(err))}") from None


def resolve_layout(layout: Layout | str | os.PathLike) -> Layout:
    """Turn what a user typed (a preset name or a file path) or a ready layout into a layout.

    Preset names win over files of the same name, so ``paper`` always means the paper's warehouse.
    """
    if isinstance(layout, Layout):
        return layout
    if isinstance(layout, str) and layout in PRESETS:
        return Layout.preset(layout)
    if not isinstance(layout, str | os.PathLike):
        raise TypeError(f"expected a Layout, preset name or path, got {type(layout).__name__}")
    if isinstance(layout, str) and not Path(layout).is_file():
        if Path(layout).suffix in LOAD_SUFFIXES and not Path(layout).exists():
            raise LayoutError(f"{layout}: layout file not found")
        raise LayoutError(
            f"{layout!r} is neither a preset ({', '.join(PRESETS)}) nor a layout file "
            f"({', '.join(LOAD_SUFFIXES)})"
        )
    return load_layout(layout)


# ---------------------------------------------------------------------- internals
def _lorr_map(problem: Path, map_file) -> Layout:
    """The layout of a LoRR problem's ``mapFile`` (relative to the problem), errors naming both."""
    if not isinstance(map_file, str) or not map_file:
        raise LayoutError(f"{problem}: field 'mapFile': expected a file name, got {show(map_file)}")
    try:
        return load_movingai(problem.parent / map_file, points=LORR_POINTS)
    except LayoutError as err:
        raise LayoutError(f"{problem}: field 'mapFile': {err}") from None


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LayoutError(f"{path}: layout file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise LayoutError(f"{path}: cannot read layout file: {err}") from None


def _quote(lines: list[str], i: int) -> str:
    return repr(lines[i]) if i < len(lines) else "end of file"


def _expect(ok: bool, source: str, field: str, what: str, value: object) -> None:
    """The ASCII fields' type checks, in the format of :class:`~agvsim.typed.ConfigError` messages."""
    if not ok:
        raise LayoutError(f"{source}: field '{field}' = {show(value)}: expected {what}")
