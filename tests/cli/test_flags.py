"""Every flag of every command that takes ``--checkpoint`` is honoured or refused, never dropped.

The run-spec flags (layout, fleet size, episode length and mode) are the checkpoint's own: a
value that differs is refused in one line naming the flag and what the checkpoint was trained on,
the checkpoint's own value (or leaving the flag out) is accepted. Every other flag is listed
below with what it does with a checkpoint, so a flag added later without a decision fails here.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import pytest

from agvsim.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parents[2]
FIVE = ROOT / "assets/checkpoints/generalist-5agv-lstm.pt"
TEN = ROOT / "assets/checkpoints/generalist-10agv-lstm.pt"

#: Flags a checkpoint decides (agvsim.runspec): a conflicting value for each, on the 5-AGV paper checkpoint.
RUN_SPEC = {"layout": ["small"], "n_agvs": ["20"], "max_steps": ["7"], "lifelong": []}

#: Every other flag of the checkpoint commands, and what it does with a checkpoint.
HONOURED = {
    "rollout": {
        "seed": "the episodes' seed",
        "episodes": "how many episodes",
        "policy": "refused beside --checkpoint",
        "checkpoint": "the actor",
        "world": "where the episodes run",
        "shield": "the actor behind a collision shield",
        "execution": "the actor executed through ADGs of rolled-out plans",
        "execution_window": "the steps rolled out per plan",
        "json": "the output format",
    },
    "evaluate": {
        "checkpoint": "the actor",
        "policy": "refused beside --checkpoint",
        "episodes": "how many episodes",
        "seed": "the episodes' seed",
        "fixed": "the run's own task set",
        "world": "where the episodes run",
        "save_trace": "episode 0 saved",
        "shield": "the actor behind a collision shield",
        "execution": "the actor executed through ADGs of rolled-out plans",
        "execution_window": "the steps rolled out per plan",
        "json": "the output format",
    },
    "validate": {
        "checkpoint": "the actor",
        "policy": "refused beside --checkpoint",
        "episodes": "episodes per rung",
        "seed": "the episodes' seed",
        "scenario": "disruptions replayed",
        "rungs": "which rungs",
        "name": "the report folder",
        "out_dir": "where reports go",
        "workers": "processes",
        "chunk": "episodes per job",
        "backoff": "the actor wrapped in back-off",
        "shield": "the actor behind a collision shield",
        "execution": "the actor executed through ADGs of rolled-out plans",
        "execution_window": "the steps rolled out per plan",
        "video": "the film",
        "timing": "the grid rungs' calibrated timing table",
        "executor": "where the jobs run (the same report)",
        "address": "the Ray cluster",
        "max_agv_contacts": "a verdict threshold",
        "max_shelf_contacts": "a verdict threshold",
        "max_deadlocks": "a verdict threshold",
        "completion_points": "a verdict threshold",
        "throughput_ratio": "a verdict threshold (lifelong)",
        "json": "the output format",
    },
    "render": {
        "world": "what is drawn",
        "checkpoint": "the actor",
        "policy": "refused beside --checkpoint",
        "camera": "the view",
        "follow_agv": "the AGV followed",
        "width": "the frame",
        "height": "the frame",
        "fps": "the video",
        "speed": "the video",
        "steps": "when the video stops",
        "video_seconds": "when the video stops",
        "tasks": "when the video stops",
        "seed": "the episode",
        "execution": "the actor executed through ADGs of rolled-out plans",
        "execution_window": "the steps rolled out per plan",
        "out": "the file",
        "gif": "a GIF beside",
        "shadows": "the look",
        "trace": "a saved episode instead (refused beside --checkpoint)",
        "quiet": "the progress",
        "json": "the output format",
    },
    "compare": {
        "layout": "the planners' cases (each checkpoint adds its own layout and fleet)",
        "n_agvs": "the planners' cases (each checkpoint adds its own layout and fleet)",
        "policy": "the planners beside the checkpoints",
        "checkpoint": "the actors",
        "episodes": "episodes per case, checkpoints too",
        "max_steps": "the episode length of every case, checkpoints too",
        "finished": "what finished AGVs do in episode mode (park or yield)",
        "lifelong_steps": "the lifelong episode of every case",
        "sweep_layout": "the sweep (planners only)",
        "sweep_n_agvs": "the sweep (planners only)",
        "sweep_steps": "the sweep (planners only)",
        "seed": "the episodes' seed",
        "out": "where results go",
        "quiet": "the progress",
        "json": "the output format",
    },
    "lorr run": {
        "problem": "the map, team, tasks and delays (a local-observation checkpoint plays them; others are refused)",
        "policy": "refused beside --checkpoint",
        "checkpoint": "the actor",
        "shield": "the actor behind a collision shield",
        "max_steps": "the ticks simulated (the problem's, not the checkpoint's)",
        "seed": "the actor's moves",
        "lorr_out": "where LoRR's output goes",
        "json": "the output format",
    },
}
CHECKPOINT_COMMANDS = {
    "rollout": ["--episodes", "1"],
    "evaluate": ["--episodes", "1"],
    "validate": [],
    "render": [],
}


def _commands():
    for name, entry in COMMANDS.items():
        for sub, fn in entry.items() if isinstance(entry, dict) else [(None, entry)]:
            if "checkpoint" in inspect.signature(fn).parameters:
                yield (name if sub is None else f"{name} {sub}"), fn


def refused(capsys, *argv) -> str:
    assert main(list(argv)) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("agvsim: error: "), lines
    return lines[0]


def test_every_flag_of_a_checkpoint_command_has_a_decision():
    seen = set()
    for name, fn in _commands():
        seen.add(name)
        flags = set(inspect.signature(fn).parameters)
        spec = flags & set(RUN_SPEC) if name in CHECKPOINT_COMMANDS else set()
        assert flags - spec == set(HONOURED[name]), name
    assert seen == set(HONOURED)


@pytest.mark.parametrize("command", sorted(CHECKPOINT_COMMANDS))
@pytest.mark.parametrize("flag", sorted(RUN_SPEC))
def test_a_flag_that_differs_from_the_checkpoint_is_refused(capsys, command, flag):
    fn = dict(_commands())[command]
    if flag not in inspect.signature(fn).parameters:
        pytest.skip(f"{command} has no --{flag}")
    option = "--" + flag.replace("_", "-")
    line = refused(capsys, command, "--checkpoint", str(FIVE), option, *RUN_SPEC[flag])
    assert line.startswith(f"agvsim: error: {option}")
    assert "trained on layout 'paper' with 5 AGVs" in line and "leave " + option + " out" in line


def test_the_default_value_given_on_purpose_is_refused_too(capsys):
    """``--n-agvs 5`` is the default, but typed on a 10-AGV checkpoint it asks for 5 AGVs."""
    line = refused(capsys, "evaluate", "--checkpoint", str(TEN), "--n-agvs", "5")
    assert "--n-agvs 5" in line and "with 10 AGVs" in line and "pass --n-agvs 10" in line


def test_the_checkpoints_own_values_are_accepted(capsys):
    plain = ["rollout", "--checkpoint", str(FIVE), "--json"]
    assert main(plain) == 0
    alone = json.loads(capsys.readouterr().out)
    own = ["--layout", "paper", "--n-agvs", "5", "--max-steps", "50"]
    assert main([*plain, *own]) == 0
    assert json.loads(capsys.readouterr().out) == alone


def test_honoured_flags_change_the_result(capsys):
    def play(*extra):
        assert main(["rollout", "--checkpoint", str(FIVE), "--json", *extra]) == 0
        return json.loads(capsys.readouterr().out)

    first = play()
    assert len(play("--episodes", "2")["episodes"]) == 2
    assert play("--seed", "3")["episodes"] != first["episodes"]


def test_evaluate_n_agvs_and_layout_no_longer_print_the_plain_figures(capsys):
    """The issue's two commands: they printed the 5-AGV paper figures as if the flags were not there."""
    for flags in (["--n-agvs", "20"], ["--layout", "warehouse-10x10"]):
        line = refused(capsys, "evaluate", "--checkpoint", str(FIVE), "--episodes", "2", *flags)
        assert flags[0] in line


def test_a_policy_runs_on_the_flags(capsys):
    assert main(["rollout", "--policy", "random", "--layout", "small", "--n-agvs", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["layout"], out["n_agvs"], out["max_steps"]) == ("small", 2, 50)


@pytest.fixture(scope="module")
def local_checkpoint(tmp_path_factory) -> Path:
    """The smallest run of the ``local`` observation (one network for any layout and fleet)."""
    from agvsim.grid import GridConfig
    from agvsim.rl import TrainConfig, Trainer

    runs = tmp_path_factory.mktemp("local")
    grid = GridConfig(n_agvs=2, max_steps=4, obs="local", obs_window=5)
    cfg = TrainConfig(name="t", layout="paper", n_envs=2, episodes=2, runs_dir=str(runs), grid=grid)
    Trainer(cfg).run()
    return runs / "t" / "checkpoint.pt"


@pytest.mark.slow
@pytest.mark.parametrize("command", ["evaluate", "rollout"])  # validate and render: the same run spec
def test_a_local_observation_checkpoint_takes_every_run_spec_flag(capsys, local_checkpoint, command):
    """Its network has no layout or fleet dimension: the run-spec flags move it instead of being refused."""
    fn = dict(_commands())[command]
    given = [f for f in sorted(RUN_SPEC) if f in inspect.signature(fn).parameters]
    flags = [arg for f in given for arg in ("--" + f.replace("_", "-"), *RUN_SPEC[f])]
    assert (
        main(
            [command, "--checkpoint", str(local_checkpoint), *CHECKPOINT_COMMANDS[command], *flags, "--json"]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["n_agvs"] == 20


@pytest.mark.slow
def test_validate_and_render_move_a_local_checkpoint_where_asked(capsys, local_checkpoint, tmp_path):
    """Its network has no layout or fleet dimension: --layout and --n-agvs move it in validate
    and render too (a paper-observation checkpoint is refused, see the tests above)."""
    moved = ["--checkpoint", str(local_checkpoint), "--layout", "small", "--n-agvs", "3"]
    validate = ["validate", *moved, "--episodes", "1", "--rungs", "async-grid", "--no-video"]
    assert main([*validate, "--out-dir", str(tmp_path), "--workers", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["layout"], report["n_agvs"]) == ("small", 3)
    assert report["rungs"]["async-grid"]["episodes"]
    film = tmp_path / "small.mp4"
    assert (
        main(["render", *moved, "--world", "grid", "--steps", "3", "--out", str(film), "--quiet", "--json"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert film.stat().st_size > 0 and out["frames"] == 4
    assert out["metrics"]["duty_steps"] > 2 * 3  # AGV-steps its own 2 AGVs could not make in 3 steps
