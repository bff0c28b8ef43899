"""A small TOML writer for our own plain data (configs, layouts): no extra dependency.

Handles strings, booleans, integers, floats, lists of those (strings one per line, so layout
rows stay readable) and nested dicts as tables; ``None`` values are left out (TOML has no
null, and every field that can be ``None`` defaults to it).
"""

from __future__ import annotations

import math


def _string(text: str) -> str:
    """A TOML basic string: escape quotes, backslashes and control characters."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    raise TypeError(f"cannot write a {type(value).__name__} as a TOML value")


def _value(key: str, value) -> list[str]:
    if isinstance(value, list | tuple):
        if value and all(isinstance(v, str) for v in value):
            return [f"{key} = ["] + [f"    {_string(v)}," for v in value] + ["]"]
        if all(isinstance(v, dict) for v in value) and value:
            raise TypeError(f"cannot write {key!r}: arrays of tables are not supported")
        items = ", ".join(_scalar(list(v)) if isinstance(v, list | tuple) else _scalar(v) for v in value)
        return [f"{key} = [{items}]"]
    return [f"{key} = {_scalar(value)}"]


def dumps(data: dict, _prefix: str = "") -> str:
    """TOML text for ``data``; nested dicts become ``[table]`` sections after the plain keys."""
    lines: list[str] = []
    tables = []
    for key, value in data.items():
        if value is None:
            continue
        if isinstance(value, dict):
            tables.append((key, value))
        else:
            lines += _value(key, value)
    for key, value in tables:
        name = f"{_prefix}{key}"
        body = dumps(value, f"{name}.")
        lines += ["", f"[{name}]", body.rstrip("\n")] if body.strip() else ["", f"[{name}]"]
    return "\n".join(lines).lstrip("\n") + "\n"
