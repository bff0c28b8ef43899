"""The collision shield (agvsim.execution.shield): PIBT over a learned policy's own preferences.

Shielded moves are never refused by the grid world (a shipped checkpoint, a dense small fleet
with random preferences, one-way lanes, a failed AGV); where the policy's first choices clash with
nothing they are kept; the same seed gives the same moves; of two AGVs that want one cell the
lower priority one gets its second preference; bad ``--shield`` input is one line, exit 2.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from agvsim.actors import load_checkpoint_actor
from agvsim.cli import main
from agvsim.episode import Hook, make_world, run_episodes
from agvsim.execution.shield import CollisionShield, PreferenceActor, with_shield
from agvsim.grid import GridConfig
from agvsim.layout import Layout
from agvsim.moves import Move
from agvsim.planners.graph import plan_graph
from agvsim.planners.pibt import pibt_step

ROOT = Path(__file__).resolve().parents[2]
TEN = ROOT / "assets/checkpoints/generalist-10agv-lstm.pt"
FIVE = ROOT / "assets/checkpoints/generalist-5agv-lstm.pt"


class RandomPreferences:
    """A stand-in for a learned policy: random probabilities over the allowed moves, from the
    env's own generator (the seed rule)."""

    name = "random preferences"
    greedy = True

    def reset(self, view, rngs):
        self.rngs = rngs

    def probabilities(self, obs, mask, view):
        p = np.stack([rng.random(mask.shape[1:]) for rng in self.rngs]) * mask
        return p / p.sum(axis=-1, keepdims=True)

    def act(self, obs, mask, view):  # unshielded: the most likely move, as a greedy policy
        return self.probabilities(obs, mask, view).argmax(axis=-1)


class Refused(Hook):
    """Counts the moves the world refused, step by step."""

    def __init__(self):
        self.refused = 0

    def on_step(self, world, actions, result, running):
        self.refused += int((result.events.refused & running[:, None]).sum())


class FailOne(Hook):
    """Breaks AGV 0 of every env down after step 5."""

    def on_step(self, world, actions, result, running):
        if int(world.t.max()) == 5:
            for env in np.flatnonzero(running).tolist():
                world.fail_agv(env, 0)


def refused_moves(actor, layout, config, episodes=4, seed=3, hooks=()):
    refused = Refused()
    world = make_world("grid", layout, config, episodes)
    metrics = run_episodes(world, actor, episodes, seed=seed, hooks=[*hooks, refused]).metrics
    assert sum(m["conflicts"] + m["obstacle_hits"] for m in metrics) == refused.refused
    return refused.refused


def test_shielded_checkpoint_moves_are_never_refused():
    trained = load_checkpoint_actor(TEN)
    assert isinstance(trained.actor, PreferenceActor)
    plain = refused_moves(trained.actor, trained.layout, trained.config)
    shielded = refused_moves(with_shield(trained.actor, "pibt"), trained.layout, trained.config)
    assert plain > 0 and shielded == 0  # the seeds are not trivially conflict-free


@pytest.mark.parametrize(
    ("layout", "n_agvs", "lifelong"), [("small", 14, False), ("small", 14, True), ("paper-oneway", 40, True)]
)
def test_a_dense_fleet_with_random_preferences_is_never_refused(layout, n_agvs, lifelong):
    lay = Layout.preset(layout)
    config = GridConfig(n_agvs=n_agvs, max_steps=60, lifelong=lifelong)
    assert refused_moves(RandomPreferences(), lay, config) > 0  # unshielded: clashes
    assert refused_moves(CollisionShield(RandomPreferences()), lay, config, hooks=[FailOne()]) == 0


def test_first_choices_that_clash_with_nothing_are_kept():
    trained = load_checkpoint_actor(TEN)
    shield = CollisionShield(trained.actor)
    seen = {"steps": 0, "kept": 0}
    wrapped = trained.actor.probabilities

    def probabilities(obs, mask, view):  # the shield's inputs, looked at before it decides
        p = wrapped(obs, mask, view)
        seen["first"], seen["waited"] = p.argmax(axis=-1), shield.waited.copy()
        seen["cells"] = np.take_along_axis(view.layout.next_cell[view.pos], seen["first"][..., None], -1)[
            ..., 0
        ]
        return p

    class Check(Hook):
        def on_step(self, world, actions, result, running):
            for e in np.flatnonzero(running).tolist():
                cells = seen["cells"][e]
                free = len(set(cells.tolist())) == len(cells)  # first choices are free cells (masks)
                if free and (seen["waited"][e] < shield.patience).all():
                    seen["steps"] += 1
                    seen["kept"] += int((actions[e] == seen["first"][e]).all())

    trained.actor.probabilities = probabilities
    world = make_world("grid", trained.layout, trained.config, 4)
    run_episodes(world, shield, 4, seed=3, hooks=[Check()])
    assert seen["steps"] > 50 and seen["kept"] == seen["steps"]


def test_the_same_seed_gives_the_same_moves_greedy_and_sampled():
    trained = load_checkpoint_actor(FIVE)
    for greedy in (True, False):
        trained.actor.greedy = greedy
        moves = []
        for _ in range(2):
            world = make_world("grid", trained.layout, trained.config, 3)
            played = run_episodes(world, CollisionShield(trained.actor), 3, seed=8, trace=True)
            moves.append([t.moves for t in played.traces])
        assert all(np.array_equal(a, b) for a, b in zip(*moves, strict=True))


def test_of_two_agvs_wanting_one_cell_the_lower_priority_gets_its_second_choice():
    layout = Layout.from_rows(["O...", "....", "....", "...S"])
    left, middle, right = (layout.cell(1, c) for c in range(3))
    p = np.zeros((1, 2, 5))
    p[0, 0, [Move.EAST, Move.SOUTH, Move.WAIT]] = 0.6, 0.3, 0.1  # AGV 0 at (1, 0): east, then south
    p[0, 1, [Move.WEST, Move.NORTH, Move.WAIT]] = 0.6, 0.3, 0.1  # AGV 1 at (1, 2): west, then north

    class Fixed:
        name, greedy = "fixed", True

        def reset(self, view, rngs): ...

        def probabilities(self, obs, mask, view):
            return p

    view = SimpleNamespace(
        layout=layout, n_envs=1, n_agvs=2, pos=np.array([[left, right]]), target=np.array([[right, left]]),
        frozen=np.zeros((1, 2), bool), ready=np.ones((1, 2), bool), phase=np.ones((1, 2), int),
    )  # fmt: skip
    mask = np.ones((1, 2, 5), np.int8)
    for high in (0, 1):
        shield = CollisionShield(Fixed())
        shield.reset(view, [np.random.default_rng(0)])
        shield.pibt[0].priority = [1.0, 0.5] if high == 0 else [0.5, 1.0]
        moves = shield.act(None, mask, view)[0]
        second = {0: Move.SOUTH, 1: Move.NORTH}
        assert moves[high] == (Move.EAST if high == 0 else Move.WEST) and moves[1 - high] == second[1 - high]
        assert shield.changed == 1
    # the PIBT step itself: with orders given, the lower agent takes its next cell
    graph, below = plan_graph(layout), layout.cell(2, 0)
    assert pibt_step(
        graph, [left, right], [0, 0], [2.0, 1.0], orders=[[middle, left], [middle, right]], swap=False
    ) == [middle, right]
    assert pibt_step(
        graph, [left, right], [0, 0], [1.0, 2.0], orders=[[middle, below], [middle]], swap=False
    ) == [below, middle]


def test_a_pushed_agv_makes_way_for_one_that_waited():
    layout = Layout.from_rows(["O...", "....", "....", "...S"])  # a one-lane aisle
    a, b = layout.cell(0, 1), layout.cell(0, 2)
    graph = plan_graph(layout)
    # a's first choice is b's cell (a push): b, pushed, cannot go back into a's cell and moves on
    nxt = pibt_step(graph, [a, b], [0, 0], [2.0, 1.0], orders=[[b, a], [b, layout.cell(0, 3)]], swap=False)
    assert nxt == [b, layout.cell(0, 3)]


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["rollout", "--policy", "pibt", "--shield", "pibt"], "gives no move probabilities"),
        (["evaluate", "--policy", "shortest-path", "--shield", "pibt"], "gives no move probabilities"),
        (["rollout", "--checkpoint", str(FIVE), "--shield", "cbs"], "unknown shield"),
        (["evaluate", "--checkpoint", str(FIVE), "--shield", "cbs"], "unknown shield"),
        (
            ["validate", "--checkpoint", str(FIVE), "--shield", "pibt", "--backoff", "2", "--no-video"],
            "--backoff",
        ),
        (["validate", "--policy", "pibt", "--shield", "pibt", "--no-video"], "gives no move probabilities"),
    ],
)
def test_bad_shield_input_is_one_line_exit_2(capsys, tmp_path, argv, says):
    if argv[0] == "validate":
        argv = [*argv, "--out-dir", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--shield" in err and says in err, err


def test_shield_flag_runs_and_is_named(capsys):
    import json

    assert main(["rollout", "--checkpoint", str(FIVE), "--shield", "pibt", "--episodes", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["shield"] == "pibt" and "collision shield" in out["policy"] and out["mean"]["conflicts"] == 0
