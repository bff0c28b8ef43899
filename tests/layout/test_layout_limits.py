"""Layouts too large to build are refused in one line before any row or array is made."""

from __future__ import annotations

import pytest

from agvsim.layout import Layout, LayoutError, WarehouseConfig, load_movingai
from agvsim.layout.limits import MAX_CELLS


def test_a_warehouse_file_of_100000_x_100000_groups_is_refused_by_layout_show(tmp_path, capsys):
    from agvsim.cli import main

    path = tmp_path / "huge.toml"
    path.write_text("group_rows = 100000\ngroup_cols = 100000\n")
    assert main(["layout", "show", "--layout", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err
    assert "group_rows=100000, group_cols=100000" in err and f"limit of {MAX_CELLS:,} cells" in err


def test_the_limit_is_on_cells_and_the_largest_layout_below_it_is_built():
    with pytest.raises(LayoutError, match="fields group_rows=683, group_cols=1"):
        WarehouseConfig(group_rows=683, group_cols=1, group_width=2046).validate()  # 2050 x 2050
    WarehouseConfig(group_rows=682, group_cols=1, group_width=2046).validate()  # 2047 x 2048: fits


def test_ascii_rows_and_movingai_maps_are_refused_before_they_are_parsed(tmp_path):
    rows = ["." * 2049] * 2049
    with pytest.raises(LayoutError, match=r"layout 'wide': its rows make a 2049 x 2049 grid"):
        Layout.from_rows(rows, name="wide")
    path = tmp_path / "huge.map"
    path.write_text("type octile\nheight 100000\nwidth 100000\nmap\n....\n")  # the body never read
    with pytest.raises(LayoutError, match=rf"^{path} lines 2-3: height 100000 and width 100000 make"):
        load_movingai(path)
