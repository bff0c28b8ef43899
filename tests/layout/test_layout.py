"""Layouts: the paper's warehouse, move tables and distances, validation messages, files."""

from __future__ import annotations

import json
import os
import re
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from agvsim.layout import (
    PRESETS,
    UNREACHABLE,
    IOPoint,
    Layout,
    LayoutError,
    WarehouseConfig,
    layout_from_dict,
    load_layout,
    load_movingai,
    resolve_layout,
    save_layout,
)
from agvsim.moves import DIRECTIONS, Move

PAPER_ASCII = """\
O...................O
.SSS.SSS.SSS.SSS.SSS.
.SSS.SSS.SSS.SSS.SSS.
.....................
.SSS.SSS.SSS.SSS.SSS.
.SSS.SSS.SSS.SSS.SSS.
.....................
.SSS.SSS.SSS.SSS.SSS.
.SSS.SSS.SSS.SSS.SSS.
.....................
.SSS.SSS.SSS.SSS.SSS.
.SSS.SSS.SSS.SSS.SSS.
.....................
.SSS.SSS.SSS.SSS.SSS.
.SSS.SSS.SSS.SSS.SSS.
.....................
.SSS.SSS.SSS.SSS.SSS.
.SSS.SSS.SSS.SSS.SSS.
O...................O"""


def where(row: int, col: int) -> str:
    return re.escape(f"(row {row}, col {col})")


def at_file(path: Path) -> str:
    """Regex for a message that starts with the file path."""
    return "^" + re.escape(str(path))


# ---------------------------------------------------------------------- reference BFS
_STEP = {Move.NORTH: (-1, 0), Move.SOUTH: (1, 0), Move.WEST: (0, -1), Move.EAST: (0, 1)}
_FLOW_MOVE = {">": Move.EAST, "<": Move.WEST, "^": Move.NORTH, "v": Move.SOUTH}


def reference_moves(layout: Layout) -> dict[int, dict[Move, int]]:
    """Allowed moves per passable cell, from the ASCII rows and flow rows alone (not next_cell)."""
    rows, w = layout.rows, len(layout.rows[0])

    def passable(r: int, c: int) -> bool:
        return 0 <= r < len(rows) and 0 <= c < w and rows[r][c] in ".+OoIi"

    moves: dict[int, dict[Move, int]] = {}
    for r in range(len(rows)):
        for c in range(w):
            if not passable(r, c):
                continue
            moves[r * w + c] = {}
            for m, (dr, dc) in _STEP.items():
                flow = layout.h_flow if m in (Move.WEST, Move.EAST) else layout.v_flow
                ch = flow[r][c] if flow is not None else "."
                if ch != "." and _FLOW_MOVE[ch] != m:
                    continue
                if passable(r + dr, c + dc):
                    moves[r * w + c][m] = (r + dr) * w + c + dc
    return moves


def reference_dist_to(layout: Layout, target: int) -> list[int]:
    """Moves from every cell to ``target`` by plain BFS on the reversed move graph."""
    into: dict[int, list[int]] = {}
    for src, outs in reference_moves(layout).items():
        for dst in outs.values():
            into.setdefault(dst, []).append(src)
    dist = [int(UNREACHABLE)] * layout.n_cells
    dist[target] = 0
    queue = deque([target])
    while queue:
        cell = queue.popleft()
        for prev in into.get(cell, []):
            if dist[prev] == UNREACHABLE:
                dist[prev] = dist[cell] + 1
                queue.append(prev)
    return dist


# ---------------------------------------------------------------------- the paper's warehouse
def test_paper_preset_golden_ascii():
    assert Layout.preset("paper").ascii() == PAPER_ASCII


def test_paper_preset_facts():
    layout = Layout.preset("paper")
    assert (layout.height, layout.width) == (19, 21)
    assert layout.n_shelves == 180
    assert layout.io_points == tuple(
        IOPoint(r, c, "output", True) for r, c in [(0, 0), (0, 20), (18, 0), (18, 20)]
    )
    assert layout.io_is_output.all() and layout.io_open.all()
    shelf_r, shelf_c = layout.rc(layout.shelf_cells)
    pick_r, pick_c = layout.rc(layout.pick_cell)
    assert layout.passable[layout.pick_cell].all()
    assert (np.abs(shelf_r - pick_r) + np.abs(shelf_c - pick_c) == 1).all()
    # Two-deep groups: the north row is picked from the aisle above, the south row from below.
    first, second = layout.shelf_cells[0], layout.shelf_cells[15]
    assert layout.rc(first) == (1, 1) and layout.rc(layout.pick_cell[0]) == (0, 1)
    assert layout.rc(second) == (2, 1) and layout.rc(layout.pick_cell[15]) == (3, 1)


@pytest.mark.parametrize("name", ["small", "paper", "paper-oneway"])
def test_path_dist_matches_reference_bfs(name):
    layout = Layout.preset(name)
    free = layout.free_cells
    targets = {int(free[0]), int(free[-1]), int(free[len(free) // 2]), *map(int, layout.io_cells)}
    targets.add(int(layout.pick_cell[layout.n_shelves // 2]))
    for target in sorted(targets):
        expected = reference_dist_to(layout, target)
        assert layout.path_dist[layout.target_slot[target]].tolist() == expected, target


@pytest.mark.parametrize("name", ["paper", "paper-oneway", "depot"])
def test_next_cell_matches_reference_moves(name):
    layout = Layout.preset(name)
    ref = reference_moves(layout)
    for cell in range(layout.n_cells):
        assert layout.next_cell[cell, Move.WAIT] == cell
        for m in DIRECTIONS:
            assert layout.next_cell[cell, m] == ref.get(cell, {}).get(m, cell), (layout.rc(cell), m)


def test_one_way_moves_against_the_flow_stay_put():
    layout = Layout.preset("paper-oneway")
    nxt = layout.next_cell
    top, col0, row3 = layout.cell(0, 5), layout.cell(5, 0), layout.cell(3, 10)
    assert nxt[top, Move.EAST] == layout.cell(0, 6) and nxt[top, Move.WEST] == top  # top ring runs east
    assert nxt[col0, Move.NORTH] == layout.cell(4, 0) and nxt[col0, Move.SOUTH] == col0  # west ring north
    assert nxt[row3, Move.WEST] == layout.cell(3, 9) and nxt[row3, Move.EAST] == row3  # inner lane west
    for r in range(layout.height):
        for c in range(layout.width):
            against = {">": Move.WEST, "<": Move.EAST}.get(layout.h_flow[r][c])
            if against is not None:
                assert nxt[layout.cell(r, c), against] == layout.cell(r, c)
            against = {"^": Move.SOUTH, "v": Move.NORTH}.get(layout.v_flow[r][c])
            if against is not None:
                assert nxt[layout.cell(r, c), against] == layout.cell(r, c)


def test_one_way_is_strongly_connected_and_never_shorter():
    one_way, two_way = Layout.preset("paper-oneway"), Layout.preset("paper")
    assert one_way.one_way and not two_way.one_way
    ow = one_way.path_dist[:, one_way.free_cells].astype(int)
    tw = two_way.path_dist[:, two_way.free_cells].astype(int)
    assert (ow < UNREACHABLE).all()
    assert (ow >= tw).all()
    assert (ow > tw).any()


# ---------------------------------------------------------------------- bad input
def test_unknown_preset():
    with pytest.raises(LayoutError, match="unknown preset 'nope'.*paper"):
        Layout.preset("nope")


@pytest.mark.parametrize("field", ["group_rows", "aisle_width"])
def test_zero_sized_field_is_named(field):
    with pytest.raises(LayoutError, match=f"field '{field}' = 0: expected an integer >= 1$"):
        Layout.from_config(WarehouseConfig(**{field: 0}))


def test_io_point_inside_a_shelf():
    cfg = WarehouseConfig(io_points=(IOPoint(0, 0), IOPoint(1, 1)))
    with pytest.raises(LayoutError, match=r"io_points\[1\] at " + where(1, 1) + " lies inside a shelf"):
        Layout.from_config(cfg)


def test_io_point_outside_the_grid():
    cfg = WarehouseConfig(io_points=(IOPoint(19, 0),))
    with pytest.raises(
        LayoutError, match=r"io_points\[0\] at " + where(19, 0) + " is outside the 19x21 grid"
    ):
        Layout.from_config(cfg)


def test_pillar_on_an_io_point():
    with pytest.raises(LayoutError, match=r"pillars\[0\] at " + where(18, 20) + " overlaps"):
        Layout.from_config(WarehouseConfig(pillars=((18, 20),)))


def test_unreachable_shelf():
    with pytest.raises(LayoutError, match="shelf at " + where(2, 2) + " has no free neighbouring cell"):
        Layout.from_config(WarehouseConfig(group_depth=3, group_width=3))


def test_disconnected_free_space():
    rows = ["O.#..", ".S#S.", "..#.O"]
    with pytest.raises(
        LayoutError, match="disconnected: .* at " + where(0, 3) + " cannot reach " + where(0, 0)
    ):
        Layout(rows)


def test_one_way_flows_that_disconnect():
    rows = ["O...", ".SS.", "...."]
    h_flow = [">>>>", "....", ">>>>"]  # nothing ever drives west, so (0, 1) never gets back to (0, 0)
    Layout(rows)  # two-way it is fine
    with pytest.raises(
        LayoutError, match=where(0, 1) + " cannot reach " + where(0, 0) + r" \(check the one-way"
    ):
        Layout(rows, h_flow=h_flow)


def test_ragged_rows():
    with pytest.raises(LayoutError, match=r"rows\[1\] has 2 characters, expected 3"):
        Layout(["O..", ".S", "..."])


def test_unknown_cell_character():
    with pytest.raises(LayoutError, match=r"rows\[2\] col 1: unknown cell character 'x'"):
        Layout(["O..", ".S.", ".x."])


def test_rows_of_wrong_type_name_the_field():
    with pytest.raises(
        LayoutError, match="^src: field 'rows' = \"O.S\": expected a non-empty list of strings$"
    ):
        layout_from_dict({"rows": "O.S"}, "src")
    with pytest.raises(LayoutError, match=r"^src: field 'io_points\[0\]\.row' = \"0\": expected an integer$"):
        layout_from_dict({"io_points": [{"row": "0", "col": 0}]}, "src")


def test_malformed_toml_names_file_and_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\nrows = [\n  "O..",\n  ".S." ".."\n]\n')
    with pytest.raises(LayoutError, match=at_file(path) + ": invalid TOML: .*line 4"):
        load_layout(path)


def test_malformed_json_names_file_line_and_column(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{\n  "rows": ["O..", ]\n}\n')
    with pytest.raises(LayoutError, match=at_file(path) + r":2:\d+: invalid JSON"):
        load_layout(path)


def test_unknown_field_in_toml(tmp_path):
    path = tmp_path / "extra.toml"
    path.write_text('rows = ["O..", ".S.", "..."]\ncolour = "red"\n')
    with pytest.raises(LayoutError, match=at_file(path) + ": unknown field 'colour'"):
        load_layout(path)
    path.write_text("group_row = 2\n")
    with pytest.raises(LayoutError, match=at_file(path) + ": unknown field 'group_row'"):
        load_layout(path)


def test_layout_errors_from_a_file_start_with_the_path(tmp_path):
    path = tmp_path / "ragged.json"
    path.write_text(json.dumps({"rows": ["O..", ".S"]}))
    with pytest.raises(LayoutError, match=at_file(path) + r": rows\[1\] has 2 characters"):
        load_layout(path)


def test_missing_file_and_unknown_suffix(tmp_path):
    with pytest.raises(LayoutError, match=at_file(tmp_path / "gone.toml") + ": layout file not found"):
        load_layout(tmp_path / "gone.toml")
    (tmp_path / "w.yaml").write_text("rows: []\n")
    with pytest.raises(
        LayoutError, match=at_file(tmp_path / "w.yaml") + r": .*'\.yaml'.*\.toml, \.json, \.map"
    ):
        load_layout(tmp_path / "w.yaml")
    with pytest.raises(LayoutError, match=r"\.toml, \.json"):
        save_layout(Layout.preset("small"), tmp_path / "w.map")


def test_movingai_bad_header(tmp_path):
    path = tmp_path / "bad.map"
    path.write_text("type octile\nheigth 3\nwidth 3\nmap\n...\n...\n...\n")
    with pytest.raises(LayoutError, match=at_file(path) + " line 2: expected 'height <int>'"):
        load_movingai(path)
    path.write_text("type octile\nheight 3\nwidth 3\nmop\n...\n...\n...\n")
    with pytest.raises(LayoutError, match=at_file(path) + " line 4: expected 'map'"):
        load_movingai(path)


def test_movingai_short_line(tmp_path):
    path = tmp_path / "short.map"
    path.write_text("type octile\nheight 3\nwidth 4\nmap\n@..@\n@..\n@..@\n")
    with pytest.raises(LayoutError, match=at_file(path) + " line 6: expected 4 characters .*got 3"):
        load_movingai(path)


def test_movingai_wrong_number_of_lines_and_unknown_character(tmp_path):
    path = tmp_path / "rows.map"
    path.write_text("type octile\nheight 3\nwidth 3\nmap\n@.@\n@.@\n")
    with pytest.raises(LayoutError, match=at_file(path) + ": header says height 3 but 2 map lines"):
        load_movingai(path)
    path.write_text("type octile\nheight 2\nwidth 3\nmap\n@.@\n@.x\n")
    with pytest.raises(LayoutError, match=at_file(path) + " line 6 column 3: unknown MovingAI character 'x'"):
        load_movingai(path)


def test_resolve_layout_neither_preset_nor_file():
    with pytest.raises(
        LayoutError, match="'no-such-layout' is neither a preset .*paper-oneway.* nor a layout file"
    ):
        resolve_layout("no-such-layout")


# ---------------------------------------------------------------------- files
@pytest.mark.parametrize("suffix", [".toml", ".json"])
@pytest.mark.parametrize("name", ["paper", "paper-oneway", "depot"])
def test_save_load_round_trip(tmp_path, name, suffix):
    layout = Layout.preset(name)
    loaded = load_layout(save_layout(layout, tmp_path / f"{name}{suffix}"))
    assert loaded == layout
    assert (loaded.name, loaded.rows, loaded.h_flow, loaded.v_flow) == (
        layout.name,
        layout.rows,
        layout.h_flow,
        layout.v_flow,
    )
    assert loaded.io_points == layout.io_points


def test_toml_writer_escapes_awkward_names(tmp_path):
    layout = Layout(["O..", ".S.", "..."], name='a "quoted" \\ name\twith é\nnewline')
    assert load_layout(save_layout(layout, tmp_path / "odd.toml")).name == layout.name


@pytest.mark.parametrize("broken", ["fsync", "replace"])
def test_save_is_atomic(tmp_path, monkeypatch, broken):
    target = tmp_path / "wh.toml"
    save_layout(Layout.preset("small"), target)
    before = target.read_bytes()

    def boom(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, broken, boom)
    with pytest.raises(OSError, match="disk full"):
        save_layout(Layout.preset("paper"), target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["wh.toml"]  # no temp file left behind


def test_save_fsyncs_a_complete_temp_file_in_the_same_directory(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append("fsync")
        real_fsync(fd)

    def replace(src, dst):
        events.append(("replace", Path(src), Path(src).read_text()))
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    target = save_layout(Layout.preset("paper"), tmp_path / "p.json")
    (_, src, text) = next(e for e in events if e != "fsync")
    assert events[0] == "fsync"  # data reached the disk before the rename
    assert src.parent == tmp_path and src != target
    assert text == target.read_text()
    assert json.loads(text) == Layout.preset("paper").to_dict()


def test_procedural_toml_loads(tmp_path):
    path = tmp_path / "mini.toml"
    path.write_text(
        'name = "mini"\ngroup_rows = 2\ngroup_cols = 3\none_way = true\nchargers = [[0, 5]]\n'
        '[[io_points]]\nrow = 0\ncol = 0\nrole = "input"\n[[io_points]]\nrow = 6\ncol = 12\n'
    )
    expected = WarehouseConfig(
        name="mini",
        group_rows=2,
        group_cols=3,
        one_way=True,
        chargers=((0, 5),),
        io_points=(IOPoint(0, 0, "input"), IOPoint(6, 12)),
    )
    layout = load_layout(path)
    assert layout == Layout.from_config(expected)
    assert (layout.height, layout.width, layout.n_shelves, len(layout.chargers)) == (7, 13, 36, 1)


def test_procedural_warehouse_table(tmp_path):
    path = tmp_path / "w.toml"
    path.write_text('name = "tiny"\n[warehouse]\ngroup_rows = 1\ngroup_cols = 2\n')
    assert load_layout(path) == Layout.from_config(WarehouseConfig(name="tiny", group_rows=1, group_cols=2))
    path.write_text("[warehouse]\ngroup_rows = 0\n")
    with pytest.raises(LayoutError, match=at_file(path) + ": .*'group_rows'"):
        load_layout(path)


MOVINGAI_MAP = """\
type octile
height 6
width 8
map
@@@@@@@@
@..G...@
@.@@.T.@
@.OO.S.@
@......@
@@@@WWWW
"""

MOVINGAI_ASCII = """\
#SSSSSS#
SO....OS
S.SS.S.S
S.SS...S
SO....OS
#SSSSSS#"""


def test_movingai_map_loads(tmp_path):
    path = tmp_path / "den6x8.map"
    path.write_text(MOVINGAI_MAP)
    layout = load_movingai(path)
    assert layout.name == "den6x8"
    assert layout.ascii() == MOVINGAI_ASCII  # swamp 'S' is passable; only the 4 corners are walls
    assert layout.n_shelves == 25
    assert [(p.row, p.col) for p in layout.io_points] == [(1, 1), (1, 6), (4, 1), (4, 6)]
    assert all(p.role == "output" and p.open for p in layout.io_points)
    assert load_layout(path) == layout
    assert resolve_layout(str(path)) == layout
    assert load_movingai(path, name="den").name == "den"


def test_movingai_corners_sharing_a_cell_get_one_point(tmp_path):
    path = tmp_path / "one.map"
    path.write_text("type octile\nheight 3\nwidth 4\nmap\n@@@@\n@..@\n@@@@\n")
    layout = load_movingai(path)
    # (1, 1) is nearest the west corners, (1, 2) the east ones; ties would go row-major.
    assert [(p.row, p.col) for p in layout.io_points] == [(1, 1), (1, 2)]
    path.write_text("type octile\nheight 3\nwidth 3\nmap\n@@@\n@.@\n@@@\n")
    assert [(p.row, p.col) for p in load_movingai(path).io_points] == [(1, 1)]


def test_resolve_layout(tmp_path):
    layout = Layout.preset("small")
    assert resolve_layout(layout) is layout
    for name in PRESETS:
        assert resolve_layout(name) == Layout.preset(name)
    path = save_layout(layout, tmp_path / "small.json")
    assert resolve_layout(path) == layout
    assert resolve_layout(str(path)) == layout
