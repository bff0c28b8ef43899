"""One run spec per command: what it plays (layout, fleet, episode length and mode, world, actor,
seed), resolved and checked once before any work, then handed down.

A command that plays episodes (``rollout``, ``evaluate``, ``validate``, ``render``) resolves its
flags with :func:`resolve_run` once. A ``--policy`` runs on the layout and grid settings the flags
give. A ``--checkpoint`` brings its own: the layout it was trained on (embedded in the file), its
fleet size, episode length and mode. A flag that would change those is refused in one line that
says what the checkpoint was trained on and what to pass instead, never dropped in silence;
giving the checkpoint's own value, or leaving the flag out, is fine. A checkpoint of the
``local`` observation (``GridConfig.obs``) has no fleet-size or layout dimension: those flags
move it to another layout, fleet, episode length or lifelong mode (:func:`move_checkpoint`).

To tell "left out" from "given the default value on purpose" (``--n-agvs 5`` on a 10-AGV
checkpoint must be refused, too), commands declare those flags' defaults with :func:`default`:
the same value, marked, so that :func:`is_default` knows the user did not type it. Switches
(``--lifelong``) are only ever turned on by the user, so ``True`` is what counts as given.

The checkpoint is loaded here, once (:func:`agvsim.actors.resolve_actor`), and the resolved
actor travels in the spec, so nothing below loads it again.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from .actors import resolve_actor
from .episode import Actor
from .grid import GridConfig
from .layout import Layout, layout_sha256, resolve_layout


class _DefaultInt(int):
    """An int flag's default, marked as not typed by the user."""


class _DefaultStr(str):
    """A string flag's default, marked as not typed by the user."""


def default(value: int | str) -> int | str:
    """``value`` marked as a flag's default (it compares, prints and computes as ``value``)."""
    if isinstance(value, bool) or not isinstance(value, int | str):
        raise TypeError(f"only int and str defaults can be marked, got {type(value).__name__}")
    return _DefaultInt(value) if isinstance(value, int) else _DefaultStr(value)


def is_default(value) -> bool:
    """Whether ``value`` is a marked default, i.e. the user left the flag out."""
    return isinstance(value, _DefaultInt | _DefaultStr)


class RunSpecError(ValueError):
    """Flags that do not fit together (or with a checkpoint); one line naming the flag."""


@dataclass(frozen=True)
class RunSpec:
    """What one command plays, resolved once: every part is final (no marked defaults left)."""

    layout: Layout
    config: GridConfig
    """Fleet size, episode length, episode or lifelong mode (and the rest of the grid rules)."""
    world: str
    seed: int
    actor: Actor
    policy: str | None = None
    """The ``--policy`` name, or None for a checkpoint."""
    checkpoint: Path | None = None

    @property
    def n_agvs(self) -> int:
        return self.config.n_agvs

    @property
    def max_steps(self) -> int:
        return self.config.max_steps

    @property
    def lifelong(self) -> bool:
        return self.config.lifelong


def _trained_on(checkpoint, layout: Layout, config: GridConfig) -> str:
    mode = "lifelong" if config.lifelong else "episode mode"
    return (
        f"checkpoint {checkpoint} was trained on layout '{layout.name}' with {config.n_agvs} AGVs, "
        f"{config.max_steps} steps per episode, {mode}"
    )


def check_checkpoint_flags(
    checkpoint, layout: Layout, config: GridConfig, given_layout=None, **given
) -> None:
    """Refuse, in one line, a flag that differs from what ``checkpoint`` was trained on.

    ``given_layout`` and ``given`` (``n_agvs``, ``max_steps``, ``lifelong``) are the flags'
    values, ``None`` or a marked default for one left out. The line names the flag, what the
    checkpoint was trained on and what to pass instead.
    """
    said = _trained_on(checkpoint, layout, config)
    layout_given = given_layout is not None and not is_default(given_layout)
    if layout_given and layout_sha256(resolve_layout(given_layout)) != layout_sha256(layout):
        raise RunSpecError(
            f"--layout {given_layout}: {said}; leave --layout out (the checkpoint carries its layout)"
        )
    for name, value in given.items():
        own = getattr(config, name)
        if value is None or value is False or is_default(value) or value == own:
            continue  # left out (a switch that is off was not given), or the checkpoint's own
        flag = "--" + name.replace("_", "-")
        if isinstance(own, bool):
            raise RunSpecError(f"{flag}: {said}; leave {flag} out")
        raise RunSpecError(f"{flag} {value}: {said}; leave {flag} out or pass {flag} {own}")


def move_checkpoint(
    layout: Layout, config: GridConfig, given_layout=None, **given
) -> tuple[Layout, GridConfig]:
    """The layout and grid config a ``local``-observation checkpoint plays with the flags given:
    its observation has no fleet-size or layout dimension, so ``--layout``, ``--n-agvs``,
    ``--max-steps`` and ``--lifelong`` take it anywhere (a flag left out keeps its own value)."""
    if given_layout is not None and not is_default(given_layout):
        layout = given_layout if isinstance(given_layout, Layout) else resolve_layout(str(given_layout))
    changes = {
        name: (bool(value) if isinstance(getattr(config, name), bool) else int(value))
        for name, value in given.items()
        if value is not None and value is not False and not is_default(value)
    }
    config = replace(config, **changes)
    layout.check_fleet(config.n_agvs, "--n-agvs")
    return layout, config


def resolve_run(
    *,
    policy: str | None = None,
    checkpoint: str | Path | None = None,
    layout: str | Layout = "paper",
    n_agvs: int | None = None,
    max_steps: int | None = None,
    lifelong: bool = False,
    world: str = "grid",
    seed: int = 0,
    greedy: bool = True,
    default_policy: str = "random",
    movable: bool = True,
) -> RunSpec:
    """The run spec of a command's flags (see the module docstring); loads a checkpoint once.

    Without a checkpoint, ``policy`` (default ``default_policy``) runs on ``layout`` with a
    :class:`GridConfig` of ``n_agvs``, ``max_steps`` and ``lifelong`` (``None``: the grid's
    defaults). With one, those flags must be left out or match it (:func:`check_checkpoint_flags`),
    unless it is a ``local``-observation checkpoint and the command can play it elsewhere
    (``movable``; ``validate`` and ``render`` play a checkpoint on its own layout and fleet).
    """
    if checkpoint is not None:
        actor, lay, config = resolve_actor(checkpoint=checkpoint, greedy=greedy)
        if movable and config.obs == "local":  # runs any layout and fleet: the flags move it there
            lay, config = move_checkpoint(
                lay, config, layout, n_agvs=n_agvs, max_steps=max_steps, lifelong=lifelong
            )
        else:
            check_checkpoint_flags(
                checkpoint, lay, config, layout, n_agvs=n_agvs, max_steps=max_steps, lifelong=lifelong
            )
        return RunSpec(lay, config, world, int(seed), actor, None, Path(checkpoint))
    base = GridConfig()
    config = GridConfig(
        n_agvs=base.n_agvs if n_agvs is None else int(n_agvs),
        max_steps=base.max_steps if max_steps is None else int(max_steps),
        lifelong=bool(lifelong),
    )
    lay = resolve_layout(layout if isinstance(layout, Layout) else str(layout))
    name = policy or default_policy
    actor, lay, config = resolve_actor(name, layout=lay, config=config)
    return RunSpec(lay, config, world, int(seed), actor, name, None)


__all__ = [
    "RunSpec",
    "RunSpecError",
    "check_checkpoint_flags",
    "default",
    "is_default",
    "move_checkpoint",
    "resolve_run",
]
