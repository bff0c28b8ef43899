"""The README: short, every relative link resolves, every command listed, its numbers from renders/.

The docs site itself is checked by ``make docs`` (``mkdocs build --strict``: links, anchors,
snippets and API references); these tests need nothing beyond the test install.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from agvsim.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
FROM = re.compile(r"<!-- rows from (renders/\S+\.md) -->")


def readme() -> str:
    return README.read_text(encoding="utf-8")


def relative_links(text: str) -> list[str]:
    """Link and image targets that are neither web addresses nor anchors on the same page."""
    return [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t) and not t.startswith("#")]


def slug(heading: str) -> str:
    """A Markdown heading's anchor: lower case, punctuation dropped, spaces to hyphens (GitHub's and
    MkDocs' rule alike for the headings linked here)."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return re.sub(r"-+", "-", text.replace(" ", "-"))


def anchors(path: Path) -> set[str]:
    heads = re.findall(r"^#{1,6} (.+)$", path.read_text(encoding="utf-8"), flags=re.M)
    return {slug(h) for h in heads}


def test_readme_is_at_most_300_lines():
    assert len(readme().splitlines()) <= 300


def test_every_relative_link_points_to_an_existing_file():
    links = relative_links(readme())
    assert len(links) >= 10  # the docs pages, the GIF
    for target in links:
        path, _, anchor = target.partition("#")
        file = (README.parent / path).resolve()
        assert file.is_file(), f"README.md links to {target}: no such file"
        assert file.is_relative_to(ROOT), f"README.md links outside the repository: {target}"
        if anchor and file.suffix == ".md":
            assert anchor in anchors(file), f"README.md links to {target}: no such heading in {path}"


def test_the_link_check_catches_a_missing_file_and_a_missing_heading(tmp_path):
    assert relative_links("[a](docs/x.md#y) ![g](r.gif) [w](https://e.org) [s](#here)") == [
        "docs/x.md#y",
        "r.gif",
    ]
    page = tmp_path / "p.md"
    page.write_text("# Title\n\n## Ablation: which reading of the paper makes it work\n")
    assert anchors(page) == {"title", "ablation-which-reading-of-the-paper-makes-it-work"}


def command_names() -> list[str]:
    """Every command ``agvsim --help`` lists: ``train``, ``layout show``, ``bench grid``, ..."""
    return [
        name if callable(entry) else f"{name} {sub}"
        for name, entry in COMMANDS.items()
        for sub in ([None] if callable(entry) else entry)
    ]


def test_the_command_table_lists_every_command_with_an_example():
    rows = [line for line in readme().splitlines() if line.startswith("| `")]
    listed = {re.match(r"\| `([^`]+)`", row).group(1): row for row in rows}
    assert "bench plan" in command_names() and "train" in command_names()
    for name in command_names():
        assert name in listed, f"README.md's command table lacks `{name}` (agvsim --help lists it)"
        assert f"`agvsim {name}" in listed[name], f"README.md: `{name}` has no example"


def test_every_table_row_is_a_row_of_the_file_it_names():
    """Numbers in the README are copied from what ``agvsim results`` wrote, never typed: after a
    regeneration, copy the rows again from the named file."""
    lines = readme().splitlines()
    marks = [(k, FROM.match(line).group(1)) for k, line in enumerate(lines) if FROM.match(line)]
    assert {name for _, name in marks} >= {
        "renders/results/learned.md",
        "renders/results/planners.md",
        "renders/results/validation.md",
    }
    for k, name in marks:
        source = set((ROOT / name).read_text(encoding="utf-8").splitlines())
        rows = []
        for line in lines[k + 1 :]:
            if not line.startswith("|"):
                break
            rows.append(line)
        assert len(rows) >= 3, f"README.md: no table after the mark of {name}"
        for row in rows:
            assert row in source, f"README.md: row {row!r} is not in {name}: copy it again from there"


@pytest.mark.parametrize("page", ["lorr.md", "execution.md", "results/index.md", "fleet.md", "api.md"])
def test_the_docs_pages_the_nav_names_exist(page):
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    assert f": {page}" in nav and (ROOT / "docs" / page).is_file()
