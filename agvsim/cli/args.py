"""Flags: parsing with tyro, one-line usage errors, clean help, and the checks every command shares.

tyro turns a command's typed, documented arguments into flags, but on its own it prints parse
errors as a large box and copies docstrings into help verbatim. :func:`parse` runs tyro without
running the command, turns its error box into one :class:`UsageError` line (``agvsim: error:
...``, exit 2, like every error a user can fix), and strips reStructuredText markup (````x````,
``:class:`y```) from the help. ``aliases`` maps a public flag onto a field whose name differs
(``--n-agvs`` onto ``ExperimentConfig.fleets``), in the arguments, the help and the errors.
"""

from __future__ import annotations

import contextlib
import functools
import io
import re
import shutil
import sys
import textwrap
from collections.abc import Callable, Mapping, Sequence
from typing import Annotated, Any

import tyro

from ..grid import GridConfig
from ..runspec import default

N_AGVS: int = default(GridConfig().n_agvs)
"""The one default fleet size of every command (the grid world's: the paper's first fleet, 5),
marked as a default (:func:`agvsim.runspec.default`) so that a checkpoint may replace it."""
MAX_STEPS: int = default(GridConfig().max_steps)
"""The default episode length of the commands that play episodes (the paper's 50), marked."""
LAYOUT: str = default("paper")
"""The default layout of the commands that play episodes (the paper's warehouse), marked."""
Switch = Annotated[bool, tyro.conf.FlagCreatePairsOff]
"""A flag that is off unless given (``--lifelong``; no ``--no-lifelong``), so on means the user asked."""


class UsageError(ValueError):
    """A flag or its value is wrong; the message is one line naming the flag and what was expected."""


class HelpShown(Exception):  # noqa: N818 - a signal, not an error
    """``--help`` was printed; the command ends with exit status 0."""


_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|obj|exc|const):`~?([^`<]*?)`")
_BOX_SIDE = "│"
_RULE = re.compile(r"^\s*[─-]{3,}\s*$")


def strip_rst(text: str) -> str:
    """``text`` without reStructuredText markup: ````x```` becomes ``x``, ``:class:`~a.B``` ``B``."""
    text = _ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1] if "~" in m.group(0) else m.group(1), text)
    return text.replace("``", "")


def _rename(text: str, aliases: Mapping[str, str]) -> str:
    for public, internal in aliases.items():
        text = re.sub(rf"{re.escape(internal)}(?![\w-])", public, text)
    return text


def clean_help(text: str, aliases: Mapping[str, str] = {}) -> str:  # noqa: B006 - never mutated
    """Help text without markup, flags renamed to their public names, boxes kept aligned."""
    width = shutil.get_terminal_size().columns  # what tyro wraps to
    lines = []
    for line in _ANSI.sub("", text).splitlines():
        boxed = len(line) > 2 and line.startswith(_BOX_SIDE) and line.endswith(_BOX_SIDE)
        inner = line[1:-1] if boxed else line
        cleaned = _rename(strip_rst(inner), aliases)
        if boxed:
            lines.append(f"{_BOX_SIDE}{cleaned.ljust(len(inner))}{_BOX_SIDE}")
        elif len(cleaned) > width and not cleaned.startswith(" "):  # a description tyro left unwrapped
            lines.append(textwrap.fill(cleaned, width))
        else:
            lines.append(cleaned.rstrip())
    return "\n".join(lines)


def error_line(text: str, prog: str, aliases: Mapping[str, str] = {}) -> str:  # noqa: B006
    """tyro's error box as one line: its message, a 'did you mean' if it has one, where help is.

    tyro draws the box with box-drawing characters, or with spaces and dashes when it decides
    the output cannot show them; both read the same here.
    """
    lines = [line.rstrip() for line in _ANSI.sub("", text).splitlines()]
    if any(line.lstrip().startswith("╭") for line in lines):
        content = [line.strip()[1:-1] for line in lines if line.strip().startswith(_BOX_SIDE)]
    else:  # plain: a title line, a rule, then the content
        content = lines[2:] if len(lines) > 2 and _RULE.match(lines[1]) else []
    said = [line for line in content if line.strip()]
    if not said:  # not a box: keep the last line that says something
        said = [line.strip() for line in lines if line.strip()]
        return _rename(said[-1] if said else f"cannot parse the flags (see {prog} --help)", aliases)
    base = min(len(line) - len(line.lstrip()) for line in said)
    sections: list[list[tuple[int, str]]] = [[]]
    for line in said:
        if _RULE.match(line):
            sections.append([])
        else:
            sections[-1].append((len(line) - len(line.lstrip()) - base, line.strip()))
    message = " ".join(words for indent, words in sections[0] if indent < 8)  # 8: the flags' own help
    for section in sections[1:]:
        if section and section[0][1].startswith("Perhaps you meant"):
            options = [words for indent, words in section[1:] if indent < 8]
            if options:
                message += f" (did you mean {' or '.join(options)}?)"
    message = re.sub(r"\s+", " ", message).strip()
    return _rename(f"{message} (see {prog} --help)", aliases)


def parse(
    f: Callable,
    args: Sequence[str],
    prog: str,
    *,
    default: Any = None,
    description: str | None = None,
    aliases: Mapping[str, str] | None = None,
) -> Any:
    """Parse ``args`` for ``f`` with tyro, without calling a function ``f``.

    Returns the instance when ``f`` is a class (a dataclass config), else the keyword arguments
    to call ``f`` with. Raises :class:`UsageError` (one line) for a parse error and
    :class:`HelpShown` after printing the help. ``aliases`` maps public flags to tyro's names;
    the tyro names themselves are refused, so each setting has one flag.
    """
    aliases = dict(aliases or {})
    args = list(args)
    for i, arg in enumerate(args):
        flag, eq, value = arg.partition("=")
        for public, internal in aliases.items():
            if flag == internal:
                raise UsageError(f"unknown flag {internal} (use {public}; see {prog} --help)")
            if flag == public:
                args[i] = internal + eq + value
    target = f
    if not isinstance(f, type):

        @functools.wraps(f)
        def target(*a, **kw):  # collects the parsed arguments instead of running the command
            return kw

    kwargs: dict[str, Any] = {"args": args, "prog": prog}
    if default is not None:
        kwargs["default"] = default
    if description is not None:
        kwargs["description"] = description
    out, err = io.StringIO(), io.StringIO()
    want_help = any(a in ("-h", "--help") for a in args)
    try:
        with (
            contextlib.redirect_stderr(err),
            contextlib.redirect_stdout(out) if want_help else contextlib.nullcontext(),
        ):
            result = tyro.cli(target, **kwargs)
    except SystemExit as exit_:
        if exit_.code in (0, None):
            print(clean_help(out.getvalue(), aliases))
            raise HelpShown() from None
        raise UsageError(error_line(err.getvalue(), prog, aliases)) from None
    sys.stderr.write(err.getvalue())  # warnings, if tyro had any
    return result


def positive(**flags: Any) -> None:
    """Refuse zero, negative or NaN values (``None``: not given; sequences: every value) in one
    line naming the flag, e.g. ``--wall-seconds must be > 0, got 0.0``."""
    for name, value in flags.items():
        flag = "--" + name.replace("_", "-")
        values = value if isinstance(value, tuple | list) else (value,)
        if not values:
            raise UsageError(f"{flag} needs at least one value")
        for v in values:
            if v is not None and not v > 0:
                raise UsageError(f"{flag} must be > 0, got {v}")


def check_seed(flags: Mapping[str, Any]) -> None:
    """Refuse a negative ``--seed`` in one line naming the flag, before any work: seeds feed numpy's
    generators, which take none below 0 (and would otherwise say only "expected non-negative
    integer", deep inside the first episode)."""
    seed = flags.get("seed")
    if isinstance(seed, int) and not isinstance(seed, bool) and seed < 0:
        raise UsageError(f"--seed must be >= 0, got {seed}")


def one_actor(policy: str | None, checkpoint, default: str | None = "random") -> str | None:
    """The ``--policy`` name to run (``default`` when neither flag is given; None with a checkpoint);
    ``--policy`` and ``--checkpoint`` exclude each other."""
    if policy is not None and checkpoint is not None:
        raise UsageError("--policy and --checkpoint exclude each other: give one actor")
    return None if checkpoint is not None else (policy or default)


def pop_switch(args: list[str], flag: str) -> bool:
    """Remove every ``flag`` from ``args``; whether there was one."""
    found = flag in args
    while flag in args:
        args.remove(flag)
    return found


def pop_value(args: list[str], flag: str) -> str | None:
    """Remove ``flag VALUE`` (or ``flag=VALUE``) from ``args`` and return VALUE (the last one given)."""
    value = None
    i = 0
    while i < len(args):
        if args[i] == flag:
            if i + 1 >= len(args) or args[i + 1].startswith("--"):
                raise UsageError(f"{flag} needs a value")
            value = args[i + 1]
            del args[i : i + 2]
        elif args[i].startswith(flag + "="):
            value = args[i].split("=", 1)[1]
            del args[i]
        else:
            i += 1
    return value


__all__ = [
    "LAYOUT",
    "MAX_STEPS",
    "N_AGVS",
    "Switch",
    "HelpShown",
    "UsageError",
    "check_seed",
    "clean_help",
    "error_line",
    "one_actor",
    "parse",
    "pop_switch",
    "pop_value",
    "positive",
    "strip_rst",
]
