"""A negative --seed is refused in one line naming the flag, by every command that takes one."""

from __future__ import annotations

import inspect

import pytest

from agvsim.cli import COMMANDS, main

#: Flags a command cannot parse without (the seed is checked once they parse, before any work).
REQUIRED = {
    "plan": ["--solver", "pibt", "--layout", "small", "--scen", "missing.scen"],
    "lorr": ["missing.json"],
}


def _seeded():
    for name, entry in COMMANDS.items():
        for sub, fn in entry.items() if isinstance(entry, dict) else [(None, entry)]:
            if "seed" in inspect.signature(fn).parameters:
                yield [name] if sub is None else [name, sub]


@pytest.mark.parametrize("command", list(_seeded()), ids=" ".join)
def test_a_negative_seed_names_the_flag(capsys, command):
    """It used to end in numpy's "expected non-negative integer", with no flag named."""
    assert main([*command, *REQUIRED.get(command[0], []), "--seed", "-1"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert lines == ["agvsim: error: --seed must be >= 0, got -1"] or (
        len(lines) == 1 and lines[0].startswith("agvsim: error: --seed -1")
    ), lines


def test_seed_zero_is_still_a_seed(capsys):
    assert main(["rollout", "--layout", "small", "--max-steps", "2", "--seed", "0", "--json"]) == 0
