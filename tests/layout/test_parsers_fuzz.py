"""Fuzz tests of every parser of user files: training configs, layout files, MovingAI maps, order logs.

Whatever a file holds, its parser must either return a valid object or raise the project's own
error type (ConfigError, LayoutError, TaskError) with one line that starts with the file, never
a traceback from deeper code. Training configs and warehouse layouts are also fuzzed field by
field: a valid file with exactly one field made wrong (wrong type or out of range) must be
refused with a message that names that field.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agvsim.layout import IOPoint, Layout, LayoutError, Rect, WarehouseConfig, load_layout, load_movingai
from agvsim.rl.config import TrainConfig, load_config, to_dict
from agvsim.tasks import TaskBatch, TaskError, load_task_csv
from agvsim.typed import RULE, ConfigError, Rule

NO_RULE = Rule()
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def depot() -> Layout:
    return Layout.preset("depot")


def assert_one_line_at(err: ValueError, path: Path) -> str:
    """The message of ``err``: one line that starts with the file it is about."""
    msg = str(err)
    assert msg.startswith(str(path)), msg
    assert len(msg.splitlines()) == 1, msg
    return msg


# ---------------------------------------------------------------------- plain data and TOML text
TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=8)
SCALARS = st.one_of(
    TEXT, st.integers(-(10**6), 10**6), st.floats(allow_nan=True, allow_infinity=True), st.booleans()
)
ANYTHING = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(TEXT, inner, max_size=3),
    max_leaves=6,
)


def toml_value(value) -> str:
    """``value`` as a TOML inline value (strings escaped, tables inline, floats as TOML spells them)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{toml_value(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"


def toml_doc(data: dict) -> str:
    return "".join(f"{toml_value(str(k))} = {toml_value(v)}\n" for k, v in data.items() if v is not None)


def plain(data):
    """``asdict`` output as a TOML/JSON document would hold it: tuples as lists, no ``None``."""
    if isinstance(data, dict):
        return {k: plain(v) for k, v in data.items() if v is not None}
    if isinstance(data, list | tuple):
        return [plain(v) for v in data]
    return data


# ---------------------------------------------------------------------- wrong values per field
def leaves(cls: type, prefix: tuple = ()) -> list[tuple[tuple, typing.Any, Rule]]:
    """``(path, hint, rule)`` of every field of dataclass ``cls``, nested tables and their fields included."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        hint, path = hints[f.name], (*prefix, f.name)
        out.append((path, hint, f.metadata.get(RULE, NO_RULE)))
        if dataclasses.is_dataclass(hint):
            out += leaves(hint, path)
    return out


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def wrong(hint, rule: Rule = NO_RULE) -> st.SearchStrategy:
    """Values that a field of type ``hint`` under ``rule`` must refuse: wrong types, out-of-range values."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        hint = next(a for a in args if a is not type(None))
        args = typing.get_args(hint)
    origin = typing.get_origin(hint)
    if dataclasses.is_dataclass(hint):
        return ANYTHING.filter(lambda v: not isinstance(v, dict))
    if origin is typing.Literal:
        return ANYTHING.filter(lambda v: not any(type(v) is type(a) and v == a for a in args))
    if origin is tuple:
        item = args[0]
        n = None if args[-1] is Ellipsis else len(args)
        not_list = ANYTHING.filter(lambda v: not isinstance(v, list))
        size = st.just(n) if n is not None else st.integers(1, 3)
        one_bad = st.tuples(size, wrong(item, rule)).map(lambda t: _with_bad_item(*t, item))
        options = [not_list, one_bad]
        if n is not None:
            options.append(st.lists(SCALARS, max_size=5).filter(lambda v: len(v) != n))
        return st.one_of(options)
    if hint is bool:
        return ANYTHING.filter(lambda v: not isinstance(v, bool))
    if hint is str:
        options = [ANYTHING.filter(lambda v: not isinstance(v, str))]
        if rule.test is not None:
            candidates = ["", ".", "..", "../../escape", "a/b", "a\\b", "-x", "ok", "two\nlines", "tab\t"]
            options.append(st.sampled_from([s for s in candidates if not rule.test(s)]))
        return st.one_of(options)
    if hint is int:
        options = [ANYTHING.filter(lambda v: not isinstance(v, int) or isinstance(v, bool))]
        options += _out_of_range(st.integers, rule, integers=True)
        return st.one_of(options)
    if hint is float:
        bad_type = ANYTHING.filter(lambda v: not _is_number(v) or not math.isfinite(v))
        return st.one_of([bad_type, *_out_of_range(st.floats, rule, integers=False)])
    raise AssertionError(f"no wrong values for {hint!r}")


def _with_bad_item(size: int, bad, item_hint) -> list:
    """A list of ``size`` valid items of type ``item_hint`` with one of them replaced by ``bad``."""
    out = [_example(item_hint)] * size
    out[size // 2] = bad
    return out


def _example(hint):
    """One valid plain value of type ``hint`` (for the items next to the wrong one)."""
    if hint is float:
        return 0.5
    if hint is int:
        return 1
    if typing.get_origin(hint) is tuple:
        return [_example(a) for a in typing.get_args(hint)]
    raise AssertionError(hint)


def _out_of_range(strategy, rule: Rule, integers: bool) -> list:
    """Strategies of numbers past each declared bound of ``rule``."""
    out = []
    if integers:
        if rule.ge is not None:
            out.append(strategy(max_value=int(rule.ge) - 1))
        if rule.gt is not None:
            out.append(strategy(max_value=int(rule.gt)))
        if rule.le is not None:
            out.append(strategy(min_value=int(rule.le) + 1))
        if rule.lt is not None:
            out.append(strategy(min_value=int(rule.lt)))
        return out
    if rule.ge is not None:
        out.append(strategy(max_value=rule.ge, exclude_max=True, allow_nan=False))
    if rule.gt is not None:
        out.append(strategy(max_value=rule.gt, allow_nan=False))
    if rule.le is not None:
        out.append(strategy(min_value=rule.le, exclude_min=True, allow_nan=False))
    if rule.lt is not None:
        out.append(strategy(min_value=rule.lt, allow_nan=False))
    return out


def replaced(data: dict, path: tuple, value) -> dict:
    """A copy of nested ``data`` with ``path`` set to ``value``."""
    out = dict(data)
    if len(path) == 1:
        out[path[0]] = value
    else:
        out[path[0]] = replaced(out.get(path[0], {}), path[1:], value)
    return out


# ---------------------------------------------------------------------- training configs
TRAIN_FIELDS = leaves(TrainConfig)
TRAIN_TABLES = [()] + [p for p, hint, _ in TRAIN_FIELDS if dataclasses.is_dataclass(hint)]
VALID_TRAIN = plain(to_dict(TrainConfig(name="fuzz", episodes=3)))


def test_every_train_field_is_fuzzed():
    names = {".".join(p) for p, _, _ in TRAIN_FIELDS}
    assert {
        "name",
        "grid.lifelong",
        "grid.reward.reach",
        "grid.tasks.abc_shelf_shares",
        "ppo.norm_adv",
    } <= names
    assert len(names) > 50


@FUZZ
@given(data=st.data())
def test_a_train_config_with_one_wrong_field_names_it(folder, data):
    path_, hint, rule = data.draw(st.sampled_from(TRAIN_FIELDS))
    value = data.draw(wrong(hint, rule))
    path = folder / "train.toml"
    path.write_text(toml_doc(replaced(VALID_TRAIN, path_, value)))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    msg = assert_one_line_at(info.value, path)
    assert f": field '{'.'.join(path_)}" in msg, (value, msg)


@FUZZ
@given(table=st.sampled_from(TRAIN_TABLES), key=TEXT, value=SCALARS)
def test_an_unknown_train_key_is_named_with_the_known_ones(folder, table, key, value):
    target = VALID_TRAIN
    for part in table:
        target = target[part]
    if key in target:
        return
    path = folder / "unknown.toml"
    path.write_text(toml_doc(replaced(VALID_TRAIN, (*table, key), value)))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    msg = assert_one_line_at(info.value, path)
    assert ": unknown field '" in msg and "(known: " in msg
    if key.isidentifier():
        assert f"unknown field '{'.'.join((*table, key))}'" in msg


@FUZZ
@given(doc=st.one_of(st.binary(max_size=200), TEXT, st.dictionaries(TEXT, ANYTHING, max_size=4)))
def test_garbage_train_configs_give_one_config_error(folder, doc):
    path = folder / "garbage.toml"
    if isinstance(doc, bytes):
        path.write_bytes(doc)
    else:
        path.write_text(doc if isinstance(doc, str) else toml_doc(doc), encoding="utf-8")
    try:
        cfg = load_config(path)
    except ConfigError as err:
        assert_one_line_at(err, path)
    else:
        assert isinstance(cfg, TrainConfig)


PATHOLOGICAL = {
    "deep": "a = " + "[" * 3000 + "]" * 3000 + "\n",
    "huge int": "a = " + "1" * 5000 + "\n",
    "huge seed": "seed = " + "9" * 30 + "\n",
    "nul": "name = 'x'\0\n",
}


@pytest.mark.parametrize("text", PATHOLOGICAL.values(), ids=PATHOLOGICAL.keys())
def test_pathological_files_give_one_error(folder, text):
    path = folder / "odd.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert_one_line_at(info.value, path)
    with pytest.raises(LayoutError) as info:
        load_layout(path)
    assert_one_line_at(info.value, path)
    json_path = folder / "odd.json"
    json_path.write_text("[" * 100_000 + "]" * 100_000 if "deep" in text else text.split(" = ")[-1])
    with pytest.raises(LayoutError) as info:
        load_layout(json_path)
    assert_one_line_at(info.value, json_path)


# ---------------------------------------------------------------------- layout files
WAREHOUSE = WarehouseConfig(
    name="fuzz",
    group_rows=2,
    group_cols=2,
    io_points=(),
    chargers=((1, 4),),
    pillars=((0, 4),),
)
VALID_WAREHOUSE = plain(
    {
        **dataclasses.asdict(WAREHOUSE),
        "io_points": [{"row": 0, "col": 0, "role": "output", "open": True}],
        "conveyors": [{"row": 6, "col": 4, "rows": 1, "cols": 1}],
    }
)
WAREHOUSE_FIELDS = [
    (p, hint, rule) for p, hint, rule in leaves(WarehouseConfig) if p[0] not in ("io_points", "conveyors")
]
ITEM_FIELDS = [("io_points", p, hint) for p, hint, _ in leaves(IOPoint)]
ITEM_FIELDS += [("conveyors", p, hint) for p, hint, _ in leaves(Rect)]
CELLS = ".SOoIi+P#C<>^v"


def test_the_valid_warehouse_file_loads(folder):
    path = folder / "ok.json"
    path.write_text(json.dumps(VALID_WAREHOUSE))
    assert load_layout(path).name == "fuzz"


def _load_or_one_error(path: Path) -> None:
    """A layout file either loads as a Layout or fails with one LayoutError line naming the file."""
    try:
        assert isinstance(load_layout(path), Layout)
    except LayoutError as err:
        assert_one_line_at(err, path)


def _write_layout(folder: Path, data, as_json: bool) -> Path:
    path = folder / ("layout.json" if as_json else "layout.toml")
    path.write_text(json.dumps(data) if as_json else toml_doc(data), encoding="utf-8")
    return path


@FUZZ
@given(data=st.data(), as_json=st.booleans())
def test_a_warehouse_file_with_one_wrong_field_names_it(folder, data, as_json):
    if data.draw(st.booleans()):
        path_, hint, rule = data.draw(st.sampled_from(WAREHOUSE_FIELDS))
        doc, field = replaced(VALID_WAREHOUSE, path_, data.draw(wrong(hint, rule))), ".".join(path_)
    else:
        table, (name,), hint = data.draw(st.sampled_from(ITEM_FIELDS))
        item = {**VALID_WAREHOUSE[table][0], name: data.draw(wrong(hint))}
        doc, field = {**VALID_WAREHOUSE, table: [item]}, f"{table}[0].{name}"
    path = _write_layout(folder, doc, as_json)
    with pytest.raises(LayoutError) as info:
        load_layout(path)
    msg = assert_one_line_at(info.value, path)
    assert f": field '{field}" in msg, msg


SMALL_INTS = st.integers(-2, 8)
LAYOUT_VALUES = st.recursive(
    st.one_of(SMALL_INTS, st.booleans(), st.text(CELLS, max_size=6), TEXT),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(["row", "col", "role", "open"]), inner)
    ),
    max_leaves=8,
)
LAYOUT_KEYS = st.sampled_from(["rows", "h_flow", "v_flow", "name", "warehouse", *VALID_WAREHOUSE]) | TEXT


@FUZZ
@given(doc=st.dictionaries(LAYOUT_KEYS, LAYOUT_VALUES, max_size=5), as_json=st.booleans())
def test_random_layout_files_load_or_give_one_layout_error(folder, doc, as_json):
    path = _write_layout(folder, doc, as_json)
    _load_or_one_error(path)


@FUZZ
@given(
    rows=st.lists(st.text(CELLS + "x \t\x0b\u2028", min_size=0, max_size=6), min_size=0, max_size=6),
    flows=st.lists(st.text(".<>^v?", max_size=6), max_size=6) | st.none(),
    name=TEXT,
    as_json=st.booleans(),
)
def test_ascii_layouts_load_or_give_one_layout_error(folder, rows, flows, name, as_json):
    doc = {"name": name, "rows": rows, **({"h_flow": flows, "v_flow": flows} if flows is not None else {})}
    path = _write_layout(folder, doc, as_json)
    _load_or_one_error(path)


@FUZZ
@given(doc=st.binary(max_size=200) | TEXT, suffix=st.sampled_from([".toml", ".json", ".map"]))
def test_garbage_layout_files_give_one_layout_error(folder, doc, suffix):
    path = folder / f"garbage{suffix}"
    path.write_bytes(doc) if isinstance(doc, bytes) else path.write_text(doc, encoding="utf-8")
    _load_or_one_error(path)


# ---------------------------------------------------------------------- MovingAI maps
HEADER_WORD = st.sampled_from(["type octile", "type", "height", "width", "map", ""]) | TEXT
NUMBER = st.integers(-1, 7).map(str) | st.sampled_from(["x", "3.0", "٣", "99999999999999999999"])


@FUZZ
@given(
    height=NUMBER,
    width=NUMBER,
    words=st.lists(HEADER_WORD, min_size=0, max_size=4),
    body=st.lists(st.text(".GS@OTW" + "x \u2028", max_size=7), max_size=7),
    shuffle=st.booleans(),
)
def test_movingai_maps_load_or_give_one_layout_error(folder, height, width, words, body, shuffle):
    header = ["type octile", f"height {height}", f"width {width}", "map"]
    if shuffle:
        header = words + header[len(words) :]
    path = folder / "fuzz.map"
    path.write_text("\n".join(header + body) + "\n", encoding="utf-8")
    try:
        assert isinstance(load_movingai(path), Layout)
    except LayoutError as err:
        assert_one_line_at(err, path)


# ---------------------------------------------------------------------- CSV order logs
COLUMNS = ["release", "kind", "shelf", "shelf_row", "shelf_col", "io", "io_row", "io_col", "order"]
TOKENS = st.one_of(
    st.integers(-3, 20).map(str),
    st.sampled_from(["", "inbound", "outbound", "INBOUND", "1.5", "1e3", "x", "10" * 15, "-0", " 7 "]),
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=4),
)


@FUZZ
@given(
    header=st.lists(st.sampled_from(COLUMNS) | TEXT, max_size=6),
    rows=st.lists(st.lists(TOKENS, max_size=7), max_size=5),
    sep=st.sampled_from([",", ";", ",,"]),
)
def test_order_logs_load_or_give_one_task_error(folder, depot, header, rows, sep):
    lines = [sep.join(header)] + [sep.join(r) for r in rows]
    path = folder / "orders.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    try:
        assert isinstance(load_task_csv(path, depot), TaskBatch)
    except TaskError as err:
        assert_one_line_at(err, path)


HEADERS = ["release,shelf", "release,kind,shelf,io", "release,kind,shelf_row,shelf_col,io_row,io_col"]
CELL = TOKENS | st.sampled_from(["10" * 12, "-" + "9" * 25, "1_0", "٣"])


@FUZZ
@given(
    header=st.sampled_from(HEADERS),
    rows=st.lists(st.lists(CELL, min_size=1, max_size=6), min_size=1, max_size=4),
)
def test_rows_of_a_good_header_load_or_give_one_task_error(folder, depot, header, rows):
    path = folder / "rows.csv"
    path.write_text("\n".join([header] + [",".join(r) for r in rows]) + "\n", encoding="utf-8")
    try:
        assert isinstance(load_task_csv(path, depot), TaskBatch)
    except TaskError as err:
        assert_one_line_at(err, path)


@FUZZ
@given(doc=st.binary(max_size=200) | TEXT)
def test_garbage_order_logs_give_one_task_error(folder, depot, doc):
    path = folder / "garbage.csv"
    path.write_bytes(doc) if isinstance(doc, bytes) else path.write_text(doc, encoding="utf-8")
    try:
        assert isinstance(load_task_csv(path, depot), TaskBatch)
    except TaskError as err:
        assert_one_line_at(err, path)
