"""One actor interface and one episode runner: the seed rule, the runner's metrics, stops, hooks,
traces, read-only views, the actor registry and the checkpoint actor."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agvsim.actors import ActorError, actor_names, make_actor, register_actor, resolve_actor
from agvsim.cli import main
from agvsim.episode import (
    Actor,
    FleetView,
    Hook,
    Stop,
    StopError,
    actor_rngs,
    make_world,
    run_episodes,
)
from agvsim.grid import GridConfig, GridCore
from agvsim.layout import Layout
from agvsim.metrics import METRICS, ROLLOUT_METRICS, ROUTE_METRICS, TRAINING_CSV
from agvsim.moves import N_MOVES
from agvsim.rl.actor import CheckpointActor
from agvsim.rl.networks import ActorCritic
from agvsim.rl.ppo import PolicyStep, collect

SMALL = Layout.preset("small")


def task_set(core: GridCore, env: int) -> dict:
    """What the seed rule fixes about an episode: start cells, tasks (queued and assigned) and assignment."""
    q = core.queue
    queued = sorted(
        zip(q.task_id[env][q.valid[env]].tolist(), q.shelf[env][q.valid[env]].tolist(), strict=True)
    )
    return {
        "pos": core.pos[env].tolist(),
        "shelf": core.task["shelf"][env].tolist(),
        "task_id": core.task["task_id"][env].tolist(),
        "phase": core.phase[env].tolist(),
        "target": core.target[env].tolist(),
        "queued": queued,
        "created": int(q.created[env]),
    }


def moves(k: int, t: int, n_agvs: int) -> np.ndarray:
    """Moves of episode ``k`` at step ``t`` that do not depend on the batch."""
    return np.random.default_rng([k, t]).integers(0, N_MOVES, n_agvs)


# ---------------------------------------------------------------------- the seed rule
def test_issue_example_world_seed_1003_is_one_task_set_for_every_batch_size():
    shelves = []
    for n_envs in (1, 8):
        core = GridCore(Layout.preset("paper"), GridConfig(n_agvs=5), n_envs=n_envs)
        core.reset(seed=1003)
        shelves.append(core.task["shelf"][0].tolist())
    assert shelves[0] == shelves[1]


@pytest.mark.parametrize("assignment", ["random", "nearest"])
def test_episode_k_is_the_same_for_one_and_eight_envs_with_lifelong_top_ups(assignment):
    """Start cells, tasks, assignment and the lifelong stream of episode k, alone or in a batch."""
    from agvsim.tasks import TaskConfig

    # Tasks released over time keep AGVs idle and the queue low, so it is topped up again and again.
    tasks = TaskConfig(assignment=assignment, n_tasks=2, batch_size=1, batch_interval=3)
    cfg = GridConfig(n_agvs=4, lifelong=True, max_steps=60, tasks=tasks)
    batch = GridCore(SMALL, cfg, n_envs=8)
    batch.reset(seed=21)
    alone = {k: GridCore(SMALL, cfg, n_envs=1) for k in (0, 3, 7)}
    for k, core in alone.items():
        core.reset(seed=21, first_episode=k)
        assert task_set(core, 0) == task_set(batch, k)
    at_reset = batch.queue.created.copy()
    for t in range(40):
        batch.step(np.stack([moves(k, t, 4) for k in range(8)]))
        for k, core in alone.items():
            core.step(moves(k, t, 4)[None])
            assert task_set(core, 0) == task_set(batch, k), (k, t)
    assert (batch.queue.created > at_reset).all()  # the stream was topped up along the way


def test_replicated_envs_all_play_episode_zero_even_after_top_ups():
    cfg = GridConfig(n_agvs=3, lifelong=True, max_steps=40)
    batch = GridCore(SMALL, cfg, n_envs=4)
    batch.reset(seed=9, replicate=True)
    single = GridCore(SMALL, cfg, n_envs=1)
    single.reset(seed=9)
    for t in range(30):
        a = moves(0, t, 3)
        batch.step(np.stack([a] * 4))
        single.step(a[None])
        for env in range(4):
            assert task_set(batch, env) == task_set(single, 0), (env, t)


def test_rollout_episodes_do_not_depend_on_how_many_are_run(capsys):
    def rewards(episodes: int) -> list[dict]:
        argv = ["rollout", "--layout", "small", "--n-agvs", "3", "--policy", "shortest-path", "--json"]
        assert main([*argv, "--episodes", str(episodes)]) == 0
        return json.loads(capsys.readouterr().out)["episodes"]

    four, five = rewards(4), rewards(5)
    assert five[:4] == four
    assert len({e["reward"] for e in five}) > 1  # the episodes differ from each other


class Sets(Hook):
    """Records each episode's task set right after reset."""

    def __init__(self):
        self.sets: dict[int, dict] = {}

    def on_reset(self, world, episodes):
        for env, k in enumerate(episodes.tolist()):
            self.sets[k] = task_set(world, env)


@pytest.mark.slow
def test_grid_and_physics_play_the_same_episodes():
    cfg = GridConfig(n_agvs=3, max_steps=4)
    actor = make_actor("shortest-path", SMALL, cfg)
    grid, physics = Sets(), Sets()
    g = run_episodes(make_world("grid", SMALL, cfg, 3), actor, 3, seed=5, hooks=[grid], trace=True)
    p = run_episodes(make_world("physics", SMALL, cfg), actor, 3, seed=5, hooks=[physics], trace=True)
    assert grid.sets == physics.sets and len(grid.sets) == 3
    assert grid.sets[0] != grid.sets[1]
    for k in range(3):  # a short episode under traffic control ends on the same cells too
        np.testing.assert_array_equal(g.traces[k].cells, p.traces[k].cells)
        assert p.traces[k].poses.shape == (5, 3, 3) and p.traces[k].contacts.shape[:2] == (4, 3)


def test_the_fixed_task_set_trained_on_is_the_one_evaluate_fixed_runs(tmp_path, monkeypatch, capsys):
    from agvsim.rl import TrainConfig, Trainer

    seen: list[dict] = []
    reset = GridCore.reset

    def spy(self, *args, **kwargs):
        out = reset(self, *args, **kwargs)
        seen.extend(task_set(self, env) for env in range(self.n_envs))
        return out

    cfg = TrainConfig(
        name="fixed", layout="small", n_envs=4, episodes=4, runs_dir=str(tmp_path), fixed_tasks=True,
        world_seed=1003, grid=GridConfig(n_agvs=2, max_steps=6),
    )  # fmt: skip
    monkeypatch.setattr(GridCore, "reset", spy)
    Trainer(cfg).run(progress=False)
    trained = list(seen)
    assert len(trained) == 4 and all(s == trained[0] for s in trained)
    seen.clear()
    ckpt = str(tmp_path / "fixed" / "checkpoint.pt")
    assert main(["evaluate", "--checkpoint", ckpt, "--fixed", "--episodes", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["fixed"] is True
    assert len(seen) == 6 and all(s == trained[0] for s in seen)  # 3 greedy + 3 sampled
    seen.clear()  # without --fixed, episode k of --seed: episode 0 of 1003 is the trained set again
    assert main(["evaluate", "--checkpoint", ckpt, "--episodes", "3", "--seed", "1003", "--json"]) == 0
    assert seen[0] == trained[0] and seen[1] != trained[0] and seen[3] == trained[0]
    capsys.readouterr()


# ---------------------------------------------------------------------- the runner
def test_runner_metrics_are_the_worlds_own():
    cfg = GridConfig(n_agvs=3, max_steps=30)
    out = run_episodes(make_world("grid", SMALL, cfg, 4), make_actor("shortest-path", SMALL, cfg), 4, seed=2)
    # The same episodes stepped by hand with the same actor and generators.
    core = GridCore(SMALL, cfg, n_envs=4)
    actor, view = make_actor("shortest-path", SMALL, cfg), FleetView(core)
    obs, mask = core.reset(seed=2)
    actor.reset(view, actor_rngs(2, range(4)))
    final: dict[int, dict] = {}
    while len(final) < 4:
        result = core.step(actor.act(obs, mask, view))
        obs, mask = result.obs, result.mask
        for j, env in enumerate(result.final_envs.tolist()):
            final.setdefault(env, {k: float(v[j]) for k, v in result.final.items()})
    for k in range(4):
        assert out.metrics[k] == {**final[k], "success": float(final[k]["tasks_done"] == 3)}


def test_a_stop_ends_each_episode_where_it_says():
    cfg = GridConfig(n_agvs=3, max_steps=50, lifelong=True)
    actor = make_actor("shortest-path", SMALL, cfg)
    out = run_episodes(make_world("grid", SMALL, cfg, 3), actor, 3, seed=0, stop=Stop(tasks=2), trace=True)
    for m, tr in zip(out.metrics, out.traces, strict=True):
        assert m["tasks_done"] >= 2 and m["steps"] < 50 and np.isnan(m["success"])
        assert len(tr.moves) == m["steps"] and sum(e[2] == "task_done" for e in tr.events) == m["tasks_done"]
        assert sum(e[2] == "task_done" and e[0] < m["steps"] for e in tr.events) < 2  # not a step later
    out = run_episodes(make_world("grid", SMALL, cfg, 2), actor, 2, seed=0, stop=Stop(steps=7))
    assert [m["steps"] for m in out.metrics] == [7.0, 7.0]
    out = run_episodes(make_world("grid", SMALL, cfg, 1), actor, 1, seed=0, stop=Stop(steps=0))
    assert out.metrics[0]["steps"] == 0


@pytest.mark.parametrize(
    ("stop", "says"),
    [
        (Stop(tasks=4), "has 3 task"),
        (Stop(sim_seconds=5.0), "no clock"),
        (Stop(steps=-1), "steps=-1"),
        (Stop(tasks=0), "tasks=0"),
    ],
)
def test_a_stop_the_world_cannot_honour_is_refused(stop, says):
    cfg = GridConfig(n_agvs=3)
    with pytest.raises(StopError, match=says):
        run_episodes(make_world("grid", SMALL, cfg, 1), make_actor("random", SMALL, cfg), stop=stop)


def test_refusals_reach_the_command_line_as_one_line(capsys):
    argv = ["render", "--world", "grid", "--layout", "small", "--n-agvs", "2", "--tasks", "5", "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "tasks=5" in err[0] and "lifelong" in err[0]
    with pytest.raises(ValueError, match="autoreset"):
        run_episodes(GridCore(SMALL, GridConfig(n_agvs=2), autoreset=True), make_actor("random", SMALL, None))


class Log(Hook):
    def __init__(self):
        self.calls: list[tuple] = []

    def on_reset(self, world, episodes):
        self.calls.append(("reset", tuple(episodes.tolist())))

    def on_step(self, world, actions, result, running):
        self.calls.append(("step", tuple(np.flatnonzero(running).tolist())))

    def on_end(self, world, env, episode, metrics):
        self.calls.append(("end", episode, metrics["steps"]))


def test_hooks_are_called_in_order_and_never_for_an_ended_episode():
    cfg = GridConfig(n_agvs=2, max_steps=40)
    log = Log()
    world = make_world("grid", SMALL, cfg, 2)
    out = run_episodes(world, make_actor("shortest-path", SMALL, cfg), 3, seed=4, hooks=[log])
    starts = [i for i, c in enumerate(log.calls) if c[0] == "reset"]
    assert [log.calls[i] for i in starts] == [("reset", (0, 1)), ("reset", (2, 3))]  # batches of two
    batches = [log.calls[starts[0] : starts[1]], log.calls[starts[1] :]]
    ended = []
    for b, calls in enumerate(batches):
        for env in (0, 1):
            k = 2 * b + env
            ends = [i for i, c in enumerate(calls) if c[0] == "end" and c[1] == k]
            if k == 3:  # the last batch's spare env plays along, never reported
                assert not ends and all(env not in c[1] for c in calls if c[0] == "step")
                continue
            assert len(ends) == 1
            ended.append(k)
            steps = [i for i, c in enumerate(calls) if c[0] == "step" and env in c[1]]
            assert len(steps) == out.metrics[k]["steps"] == calls[ends[0]][2]
            assert max(steps) < ends[0]  # every step of the episode comes before its end, none after
    assert sorted(ended) == [0, 1, 2] and log.calls[-1][0] == "end"


def test_the_trace_follows_the_world():
    cfg = GridConfig(n_agvs=3, max_steps=30)
    out = run_episodes(
        make_world("grid", SMALL, cfg, 2), make_actor("random", SMALL, cfg), 2, seed=1, trace=True
    )
    for m, tr in zip(out.metrics, out.traces, strict=True):
        assert tr.cells.shape == (m["steps"] + 1, 3) and tr.moves.shape == (m["steps"], 3)
        steps = np.abs(np.diff(tr.cells, axis=0))
        assert set(np.unique(steps).tolist()) <= {0, 1, SMALL.width}  # one cell per step at most
        counted = {kind: sum(e[2] == kind for e in tr.events) for kind in ("task_done", "conflict")}
        assert counted == {"task_done": m["tasks_done"], "conflict": m["conflicts"]}


# ---------------------------------------------------------------------- actors
class Vandal:
    name = "vandal"

    def reset(self, view, rngs):
        pass

    def act(self, obs, mask, view):
        view.pos[0, 0] = 0
        return np.zeros(mask.shape[:2], dtype=np.int64)


def test_actors_cannot_write_the_view():
    cfg = GridConfig(n_agvs=2)
    core = GridCore(SMALL, cfg)
    core.reset(seed=0)
    view = FleetView(core)
    for name in ("pos", "target", "phase", "failed", "frozen", "io_wait", "t", "io_open"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(view, name).reshape(-1)[0] = 1
        with pytest.raises(AttributeError):
            setattr(view, name, None)
    with pytest.raises(ValueError, match="read-only"):
        run_episodes(make_world("grid", SMALL, cfg, 1), Vandal())


def test_every_actor_name_resolves_and_plays_an_episode():
    cfg = GridConfig(n_agvs=2, max_steps=5)
    names = actor_names()
    assert {"random", "shortest-path"} <= set(names)
    for name in names:
        actor = make_actor(name, SMALL, cfg)
        assert isinstance(actor, Actor) and actor.name
        out = run_episodes(make_world("grid", SMALL, cfg, 2), actor, 2, seed=0)
        assert len(out.metrics) == 2 and all(m["steps"] <= 5 for m in out.metrics)
    with pytest.raises(ActorError, match="random, "):
        make_actor("clever", SMALL, cfg)
    with pytest.raises(ActorError, match="already registered"):
        register_actor("random", lambda layout, config: None)


def test_actors_draw_each_envs_numbers_from_its_own_generator():
    """A random actor's moves in episode k do not depend on the other episodes of the batch."""
    cfg = GridConfig(n_agvs=3, max_steps=12)
    one = run_episodes(
        make_world("grid", SMALL, cfg, 1), make_actor("random", SMALL, cfg), 3, seed=8, trace=True
    )
    all3 = run_episodes(
        make_world("grid", SMALL, cfg, 3), make_actor("random", SMALL, cfg), 3, seed=8, trace=True
    )
    for a, b in zip(one.traces, all3.traces, strict=True):
        np.testing.assert_array_equal(a.moves, b.moves)


def test_checkpoint_actor_moves_are_the_training_policy_steps():
    from agvsim.rl import TrainConfig

    cfg = TrainConfig(layout="small", grid=GridConfig(n_agvs=3, max_steps=12))
    core = GridCore(SMALL, cfg.grid, n_envs=1)
    core.rng = np.random.default_rng(0)
    net = ActorCritic(core.spec, 3, seed=4)
    for greedy in (True, False):
        ro = collect(core, net, cfg.window, np.random.default_rng(11), greedy=greedy)
        actor = CheckpointActor(cfg, net, SMALL, greedy=greedy)
        actor.reset(FleetView(core), [np.random.default_rng(11)])
        for t in range(len(ro.actions)):
            np.testing.assert_array_equal(actor.act(ro.obs[t], ro.masks[t], None), ro.actions[t])
    # And the step itself is the one PolicyStep: windows start with the first observation.
    step = PolicyStep(net, cfg.window)
    step.start(ro.obs[0])
    w, *_ = step(ro.masks[0], greedy=True)
    assert (w == ro.obs[0][:, :, None]).all()


def test_a_checkpoint_runs_on_its_own_layout_only(tiny_checkpoint):
    ckpt = tiny_checkpoint(n_agvs=2, max_steps=4)
    actor, layout, config = resolve_actor(checkpoint=ckpt)
    assert layout == SMALL and config == GridConfig(n_agvs=2, max_steps=4) and "checkpoint.pt" in actor.name
    with pytest.raises(ActorError, match="trained on layout"):
        resolve_actor(checkpoint=ckpt, layout="paper")
    with pytest.raises(ValueError, match="trained on layout"):
        run_episodes(make_world("grid", Layout.preset("paper"), config, 1), actor)


def test_rollout_and_evaluate_take_a_policy_or_a_checkpoint(tiny_checkpoint, capsys):
    ckpt = str(tiny_checkpoint(n_agvs=2, max_steps=4))
    assert main(["rollout", "--checkpoint", ckpt, "--episodes", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["n_agvs"] == 2 and data["layout"] == "small" and len(data["episodes"]) == 2
    assert (
        main(["evaluate", "--policy", "shortest-path", "--layout", "small", "--episodes", "2", "--json"]) == 0
    )
    data = json.loads(capsys.readouterr().out)
    assert set(data["shortest-path"]) == set(ROUTE_METRICS) and len(data["runs"]["shortest-path"]) == 2
    assert main(["rollout", "--policy", "random", "--checkpoint", ckpt]) == 2
    assert "exclude each other" in capsys.readouterr().err


# ---------------------------------------------------------------------- metric names
def test_every_reported_metric_has_one_registered_name_label_and_format():
    from agvsim.physics.asynchronous import ASYNC_METRICS
    from agvsim.physics.world import PHYSICAL_METRICS
    from agvsim.rl.train import CSV_FIELDS

    cfg = GridConfig(n_agvs=2, max_steps=3)
    reported = run_episodes(make_world("grid", SMALL, cfg, 1), make_actor("random", SMALL, cfg)).metrics[0]
    for name in [
        *reported,
        *PHYSICAL_METRICS,
        *ASYNC_METRICS,
        *ROLLOUT_METRICS,
        *ROUTE_METRICS,
        *TRAINING_CSV,
    ]:
        assert name in METRICS, name
    assert CSV_FIELDS[3:] == TRAINING_CSV
    assert len({m.label for m in METRICS.values()}) == len(METRICS)
    assert METRICS["success"].format(float("nan")) == "nan" and METRICS["reward"].format(3.14159) == "3.1"


def test_physics_render_honours_tasks(capsys, tmp_path):
    from agvsim.render import RenderUnavailable, check_egl, read_video

    try:
        check_egl()
    except RenderUnavailable as err:
        pytest.skip(f"EGL unavailable: {str(err).splitlines()[0]}")
    out = tmp_path / "tasks.mp4"
    argv = ["render", "--layout", "small", "--n-agvs", "2", "--width", "160", "--height", "128", "--fps", "2"]
    argv += ["--speed", "4", "--lifelong", "--policy", "shortest-path", "--tasks", "1", "--quiet", "--json"]
    assert main([*argv, "--out", str(out)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["metrics"]["tasks_done"] >= 1 and data["steps"] < 50
    assert read_video(out)[0] == data["frames"] > 1
