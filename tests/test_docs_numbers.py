"""Every number table in the docs comes from a file under ``renders/`` that a command regenerates.

A Markdown table with a digit in a body cell, in README.md or a page of docs/, must be a snippet
include (``--8<-- "renders/results/learned.md"``, written by ``agvsim results``), not numbers pasted
by hand, which go stale. Reference data that no run measures (layout parameters, a move table) may
stay inline behind an explicit marker on the line before it, with its reason:
``<!-- not-a-result: layout parameters -->``. The allowlist is kept honest: a marker needs a reason
and must stand right before a number table, and an included file outside ``renders/`` is held to
the same rule.

The README cannot include files (GitHub renders it as it is), so its result tables are rows copied
from a file under ``renders/``, named on the line before (``<!-- rows from renders/results/X.md -->``):
such a mark must name an existing file under ``renders/`` and stand right before a number table;
``tests/test_docs.py`` checks that every row is still a row of that file.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"^<!--\s*not-a-result:\s*(?P<reason>.*?)\s*-->$")
SNIPPET = re.compile(r"""^\s*--8<--\s+["'](?P<path>[^"']+)["']\s*$""")
FENCE = re.compile(r"^\s*(```|~~~)")
ROWS_FROM = re.compile(r"^<!--\s*rows from\s+(?P<path>\S+)\s*-->$")


def doc_files() -> list[Path]:
    docs = ROOT / "docs"
    return [ROOT / "README.md", *(sorted(docs.rglob("*.md")) if docs.is_dir() else [])]


def _is_separator(line: str) -> bool:
    return bool(line.strip().strip("|").strip()) and set(line.strip()) <= set("|-: ")


def problems(text: str, where: str, root: Path = ROOT, seen: frozenset[Path] = frozenset()) -> list[str]:
    """What breaks the rule in ``text`` (a file's Markdown), one line each naming ``where:line``."""
    found: list[str] = []
    lines = text.splitlines()
    fenced = False
    k = 0
    while k < len(lines):
        line = lines[k]
        if FENCE.match(line):
            fenced = not fenced
        elif not fenced and (snippet := SNIPPET.match(line)):
            found += _snippet_problems(snippet["path"], f"{where}:{k + 1}", root, seen)
        elif not fenced and (marker := MARKER.match(line.strip())):
            after = k + 1
            while after < len(lines) and not lines[after].strip():
                after += 1
            block = _table_at(lines, after)
            if not marker["reason"]:
                found.append(f"{where}:{k + 1}: not-a-result marker without a reason")
            if block is None or not _has_numbers(block):
                found.append(f"{where}:{k + 1}: not-a-result marker not followed by a number table")
            k = after + (len(block) if block else 0)
            continue
        elif not fenced and (rows := ROWS_FROM.match(line.strip())):
            block = _table_at(lines, k + 1)
            found += _rows_problems(rows["path"], block, f"{where}:{k + 1}", root)
            k += 1 + (len(block) if block else 0)
            continue
        elif not fenced and (block := _table_at(lines, k)) is not None:
            if _has_numbers(block):
                found.append(
                    f"{where}:{k + 1}: a number table pasted by hand: include it from renders/ "
                    '(--8<-- "renders/...") or mark it <!-- not-a-result: why -->'
                )
            k += len(block)
            continue
        k += 1
    return found


def _table_at(lines: list[str], k: int) -> list[str] | None:
    """The table starting at line ``k`` (header, separator, body), or None if there is none."""
    if k + 1 >= len(lines) or not lines[k].lstrip().startswith("|") or not _is_separator(lines[k + 1]):
        return None
    end = k + 2
    while end < len(lines) and lines[end].lstrip().startswith("|"):
        end += 1
    return lines[k:end]


def _has_numbers(block: list[str]) -> bool:
    return any(re.search(r"\d", line) for line in block[2:])


def _rows_problems(path: str, block: list[str] | None, where: str, root: Path) -> list[str]:
    """A ``rows from`` mark: its file lies under renders/ and a number table follows at once."""
    found = []
    if not path.startswith("renders/") or not (root / path).is_file():
        found.append(f"{where}: rows from {path}, which is not a file under renders/")
    if block is None or not _has_numbers(block):
        found.append(f"{where}: rows-from mark not followed by a number table")
    return found


def _snippet_problems(path: str, where: str, root: Path, seen: frozenset[Path]) -> list[str]:
    target = (root / path).resolve()
    if not target.is_file():
        return [f"{where}: includes {path}, which does not exist"]
    if path.startswith("renders/") or target in seen:
        return []
    return problems(target.read_text(encoding="utf-8"), path, root, seen | {target})


# ---------------------------------------------------------------------- the rule itself
TABLE = "| layout | AGVs |\n|---|---|\n| paper | 5 |\n"


def test_a_pasted_number_table_is_found():
    [problem] = problems(f"# Results\n\n{TABLE}", "page.md")
    assert problem.startswith("page.md:3: a number table pasted by hand")


def test_includes_markers_code_and_words_pass(tmp_path):
    (tmp_path / "renders").mkdir()
    (tmp_path / "renders/t.md").write_text(TABLE)
    text = (
        '--8<-- "renders/t.md"\n\n'
        f"<!-- not-a-result: layout parameters -->\n{TABLE}\n"
        f"```\n{TABLE}```\n\n"
        "| command | what |\n|---|---|\n| `agvsim plan` | a plan |\n"
    )
    assert problems(text, "page.md", tmp_path) == []


def test_the_allowlist_stays_honest(tmp_path):
    text = (
        "<!-- not-a-result: -->\n" + TABLE + "\n<!-- not-a-result: nothing here -->\n\nwords\n"
        '\n--8<-- "renders/missing.md"\n\n--8<-- "docs/pasted.md"\n'
    )
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs/pasted.md").write_text(TABLE)
    found = problems(text, "page.md", tmp_path)
    assert found == [
        "page.md:1: not-a-result marker without a reason",
        "page.md:6: not-a-result marker not followed by a number table",
        "page.md:10: includes renders/missing.md, which does not exist",
        found[3],
    ]
    assert found[3].startswith("docs/pasted.md:1: a number table pasted by hand")


def test_rows_copied_from_renders_pass_only_right_under_a_mark_naming_a_file_there(tmp_path):
    (tmp_path / "renders").mkdir()
    (tmp_path / "renders/t.md").write_text(TABLE)
    (tmp_path / "t.md").write_text(TABLE)
    assert problems(f"<!-- rows from renders/t.md -->\n{TABLE}", "README.md", tmp_path) == []
    text = (
        f"<!-- rows from renders/gone.md -->\n{TABLE}\n"
        f"<!-- rows from t.md -->\n{TABLE}\n"
        f"<!-- rows from renders/t.md -->\n\n{TABLE}"
    )
    assert problems(text, "README.md", tmp_path) == [
        "README.md:1: rows from renders/gone.md, which is not a file under renders/",
        "README.md:6: rows from t.md, which is not a file under renders/",
        "README.md:11: rows-from mark not followed by a number table",
        "README.md:13: a number table pasted by hand: include it from renders/ "
        '(--8<-- "renders/...") or mark it <!-- not-a-result: why -->',
    ]


# ---------------------------------------------------------------------- the docs
def _pages() -> list:
    """Each page its own case, so that a failure names the page it is on and hides no other."""
    return [pytest.param(path, id=path.relative_to(ROOT).as_posix()) for path in doc_files()]


@pytest.mark.parametrize("path", _pages())
def test_every_number_table_in_the_docs_comes_from_renders(path):
    found = problems(path.read_text(encoding="utf-8"), path.relative_to(ROOT).as_posix())
    assert not found, f"{len(found)} number tables not from renders/:\n" + "\n".join(found)
