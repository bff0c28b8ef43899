"""Configs are typed: every field of every config is checked for type and range where it is read.

Each case of the original bug (a TOML config that trained with a setting inverted, crashed late,
gave a traceback or was silently rounded) is here with the exact one-line message it gives now,
both from :func:`load_config` and through ``agvsim train --config``.
"""

from __future__ import annotations

import dataclasses

import pytest

from agvsim.cli import main
from agvsim.grid import GridConfig
from agvsim.layout import LayoutError, WarehouseConfig, layout_from_dict
from agvsim.physics import AGVConfig, ControllerConfig, PhysicsConfig
from agvsim.rl.config import PPOConfig, TrainConfig, from_dict, load_config, to_dict
from agvsim.rl.experiment import ExperimentConfig, run_experiment
from agvsim.tasks import TaskConfig, TaskError
from agvsim.typed import ConfigError

FOLDER = "a plain folder name (not empty, no '/' or '\\', not '.' or '..', not starting with '-')"

# (TOML body, message after "<file>: ")
DEFECTS = [
    ('[grid]\nlifelong = "false"\n', """field 'grid.lifelong' = "false": expected true or false"""),
    ('[grid]\naction_masks = "false"\n', """field 'grid.action_masks' = "false": expected true or false"""),
    ('[ppo]\nnorm_adv = "no"\n', """field 'ppo.norm_adv' = "no": expected true or false"""),
    ('threshold = "high"\n', """field 'threshold' = "high": expected a number or None"""),
    ('[ppo]\nlr = "fast"\n', """field 'ppo.lr' = "fast": expected a number > 0"""),
    ("n_envs = 2.5\n", "field 'n_envs' = 2.5: expected an integer >= 1"),
    ("name = 5\n", f"field 'name' = 5: expected {FOLDER}"),
    ("grid = 5\n", "field 'grid' = 5: expected a table"),
    ('[grid.reward]\nreach = "x"\n', """field 'grid.reward.reach' = "x": expected a number"""),
    ("episodes = 4.5\n", "field 'episodes' = 4.5: expected an integer >= 1"),
    ("[ppo]\nlr = -1.0\n", "field 'ppo.lr' = -1.0: expected a number > 0"),
    ('name = "../../escape"\n', f"""field 'name' = "../../escape": expected {FOLDER}"""),
]
MORE = [
    ("[ppo]\ngamma = 1.5\n", "field 'ppo.gamma' = 1.5: expected a number in [0, 1]"),
    ("[ppo]\nepochs = 0\n", "field 'ppo.epochs' = 0: expected an integer >= 1"),
    ("threshold = nan\n", "field 'threshold' = nan: expected a finite number or None"),
    ("seed = true\n", "field 'seed' = true: expected an integer >= 0"),
    ('method = "ppo"\n', """field 'method' = "ppo": expected one of "lstm", "mlp\""""),
    ('name = "."\n', f"""field 'name' = ".": expected {FOLDER}"""),
    ('name = "-rf"\n', f"""field 'name' = "-rf": expected {FOLDER}"""),
    ('name = "a\\\\b"\n', f"""field 'name' = "a\\\\b": expected {FOLDER}"""),
    ("[grid]\nn_agvs = 0\n", "field 'grid.n_agvs' = 0: expected an integer >= 1"),
    (
        '[grid]\nprogress = "manhattan"\n',
        """field 'grid.progress' = "manhattan": expected one of "euclidean", "path\"""",
    ),
    ("[grid.tasks]\nn_tasks = 0\n", "field 'grid.tasks.n_tasks' = 0: expected an integer >= 1 or None"),
    (
        "[grid.tasks]\ninbound_fraction = 2\n",
        "field 'grid.tasks.inbound_fraction' = 2: expected a number in [0, 1]",
    ),
    (
        "[grid.tasks]\nabc_shelf_shares = [0.5, 0.5]\n",
        "field 'grid.tasks.abc_shelf_shares' = [0.5, 0.5]: expected three numbers > 0 summing to 1",
    ),
    (
        '[grid.tasks]\nabc_demand_shares = [0.5, "x", 0.5]\n',
        """field 'grid.tasks.abc_demand_shares[1]' = "x": expected a number > 0""",
    ),
    ("ppo = [1, 2]\n", "field 'ppo' = [1, 2]: expected a table"),
    (
        "[grid.reward]\nspeed = 1\n",
        "unknown field 'grid.reward.speed' (known: reach, progress, wait, step, obstacle, potential)",
    ),
]


@pytest.mark.parametrize(("body", "message"), DEFECTS + MORE)
def test_a_bad_field_is_one_line_naming_file_field_value_and_rule(tmp_path, body, message):
    path = tmp_path / "x.toml"
    path.write_text(body)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == f"{path}: {message}"


@pytest.mark.parametrize(("body", "message"), DEFECTS)
def test_the_cli_refuses_a_bad_config_before_any_run_folder_exists(capsys, tmp_path, body, message):
    path, runs = tmp_path / "x.toml", tmp_path / "runs"
    path.write_text(f'runs_dir = "{runs.as_posix()}"\n' + body)
    assert main(["train", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == f"agvsim: error: {path}: {message}\n"
    assert not runs.exists() and not (tmp_path / "escape").exists()


def test_a_name_flag_that_leaves_runs_dir_is_refused(capsys, tmp_path):
    runs = tmp_path / "runs"
    assert main(["train", "--name", "../escape", "--runs-dir", str(runs)]) == 2
    assert capsys.readouterr().err == f"""agvsim: error: --name "../escape": expected {FOLDER}\n"""
    assert not runs.exists() and not (tmp_path / "escape").exists()


def test_range_flags_get_the_same_checks_as_files(capsys, tmp_path):
    assert main(["train", "--ppo.lr", "-1", "--runs-dir", str(tmp_path / "runs")]) == 2
    assert capsys.readouterr().err == "agvsim: error: --ppo.lr -1.0: expected a number > 0\n"
    assert not (tmp_path / "runs").exists()


def test_validate_names_nested_fields_without_a_file():
    cases = [
        (
            TrainConfig(grid=GridConfig(lifelong="false")),
            """field 'grid.lifelong' = "false": expected true or false""",
        ),
        (TrainConfig(ppo=PPOConfig(lr=0.0)), "field 'ppo.lr' = 0.0: expected a number > 0"),
        (TrainConfig(episodes=4.5), "field 'episodes' = 4.5: expected an integer >= 1"),
        (TrainConfig(grid=5), "field 'grid' = 5: expected a GridConfig"),
    ]
    for cfg, message in cases:
        with pytest.raises(ConfigError) as info:
            cfg.validate()
        assert str(info.value) == message
    with pytest.raises(ConfigError, match=r"^field 'n_agvs' = 0: expected an integer >= 1$"):
        GridConfig(n_agvs=0).validate()
    with pytest.raises(TaskError, match=r"^field 'batch_interval' = -1: expected an integer >= 0$"):
        TaskConfig(batch_interval=-1).validate()
    TrainConfig().validate()


def test_int_fields_take_no_bool_and_float_fields_take_integers(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text("window = 3\n[ppo]\nlr = 1\nclip = 0\n")
    with pytest.raises(ConfigError, match=r"field 'ppo\.clip' = 0: expected a number > 0$"):
        load_config(path)
    path.write_text("window = 3\n[ppo]\nlr = 1\n")
    cfg = load_config(path)
    assert cfg.window == 3 and cfg.ppo.lr == 1.0 and isinstance(cfg.ppo.lr, float)


def test_checkpoint_config_round_trip_and_errors():
    cfg = TrainConfig(name="x", threshold=5.0, grid=GridConfig(tasks=TaskConfig(n_tasks=3)))
    assert from_dict(TrainConfig, to_dict(cfg), "checkpoint config") == cfg
    data = to_dict(cfg)
    data["grid"]["tasks"]["abc_shelf_shares"] = [0.2, 0.3, 0.5]  # a JSON/TOML list reads as the tuple
    assert from_dict(TrainConfig, data, "checkpoint config") == cfg
    data["grid"]["max_steps"] = "50"
    with pytest.raises(ConfigError) as info:
        from_dict(TrainConfig, data, "checkpoint config")
    assert str(info.value) == """checkpoint config: field 'grid.max_steps' = "50": expected an integer >= 1"""


def test_missing_and_unreadable_config_files(tmp_path):
    with pytest.raises(ConfigError, match=r": config file not found$"):
        load_config(tmp_path / "gone.toml")
    (tmp_path / "bad.toml").write_bytes(b"name = \xff\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: cannot read config file"):
        load_config(tmp_path / "bad.toml")
    (tmp_path / "bad.toml").write_text("name = \n")
    with pytest.raises(ConfigError, match=r"bad\.toml: invalid TOML"):
        load_config(tmp_path / "bad.toml")


# ---------------------------------------------------------------------- physics and experiments
@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: PhysicsConfig(timestep=0.0), "field 'timestep' = 0.0: expected a number > 0"),
        (lambda: PhysicsConfig(decor="yes"), """field 'decor' = "yes": expected true or false"""),
        (lambda: PhysicsConfig(render_width=640.0), "field 'render_width' = 640.0: expected an integer >= 1"),
        (lambda: PhysicsConfig(solver="pgs"), """field 'solver' = "pgs": expected one of "newton", "cg\""""),
        (lambda: AGVConfig(mass=float("inf")), "field 'mass' = inf: expected a finite number > 0"),
        (lambda: AGVConfig(mass=2.0), "field 'mass' = 2.0: expected more than twice wheel_mass (1.5)"),
        (
            lambda: ControllerConfig(brake_fraction=1.5),
            "field 'brake_fraction' = 1.5: expected a number in (0, 1]",
        ),
        (
            lambda: PhysicsConfig(timestep=0.01),
            "field 'agv.wheel_timeconst' = 0.004: expected at least two timesteps (0.02)",
        ),
    ],
)
def test_physics_configs_check_every_field_when_built(build, message):
    with pytest.raises(ConfigError) as info:
        build()
    assert str(info.value) == message


def test_physics_checks_across_fields_are_named_under_the_nested_field():
    from agvsim.typed import read

    with pytest.raises(ConfigError) as info:
        read(PhysicsConfig, {"agv": {"mass": 2.0}}, "physics.toml")
    assert (
        str(info.value) == "physics.toml: field 'agv.mass' = 2.0: expected more than twice wheel_mass (1.5)"
    )
    assert read(PhysicsConfig, {"agv": {"mass": 50}}, "p").agv.mass == 50.0


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"name": "a/b"}, f"""field 'name' = "a/b": expected {FOLDER}"""),
        ({"fleets": ()}, "field 'fleets' = []: expected a non-empty list of integers >= 1"),
        ({"fleets": (5, 0)}, "field 'fleets[1]' = 0: expected an integer >= 1"),
        ({"methods": ("ppo",)}, """field 'methods[0]' = "ppo": expected one of "lstm", "mlp\""""),
        ({"groups": 0}, "field 'groups' = 0: expected an integer >= 1"),
        ({"workers": 0}, "field 'workers' = 0: expected an integer >= 1"),
        ({"executor": "dask"}, """field 'executor' = "dask": expected one of "local", "ray\""""),
        ({"ppo": PPOConfig(gamma=-0.1)}, "field 'ppo.gamma' = -0.1: expected a number in [0, 1]"),
    ],
)
def test_experiment_config_is_checked_before_anything_runs(tmp_path, changes, message):
    cfg = dataclasses.replace(
        ExperimentConfig(runs_dir=str(tmp_path / "runs"), out_dir=str(tmp_path / "out")), **changes
    )
    with pytest.raises(ConfigError) as info:
        run_experiment(cfg)
    assert str(info.value) == message
    assert not (tmp_path / "runs").exists() and not (tmp_path / "out").exists()


def test_experiment_runs_stay_inside_runs_dir():
    from agvsim.rl.experiment import plan

    runs = plan(ExperimentConfig(name="exp", runs_dir="r", fleets=(2,), methods=("mlp",), groups=1, seeds=1))
    assert [(r.runs_dir, r.name) for r in runs] == [("r/exp", "2agv-mlp-g0-s0")]
    for r in runs:
        r.validate()


# ---------------------------------------------------------------------- layout files
@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"group_rows": True}, "field 'group_rows' = true: expected an integer >= 1"),
        ({"border": -1}, "field 'border' = -1: expected an integer >= 0"),
        ({"one_way": "yes"}, """field 'one_way' = "yes": expected true or false"""),
        ({"name": 5}, "field 'name' = 5: expected a string"),
        ({"chargers": [[1]]}, "field 'chargers[0]' = [1]: expected a list of 2 integers"),
        ({"pillars": [[1, 2.0]]}, "field 'pillars[0][1]' = 2.0: expected an integer"),
        ({"io_points": [{"row": 0}]}, "field 'io_points[0].col' is missing: expected an integer"),
        (
            {"io_points": [{"row": 0, "col": 0, "role": "in"}]},
            """field 'io_points[0].role' = "in": expected one of "input", "output\"""",
        ),
        ({"conveyors": 3}, "field 'conveyors' = 3: expected a list of tables"),
        (
            {"one_way": True, "border": 0},
            "field 'border' = 0: expected at least 1 with one_way: the outer ring carries the loop",
        ),
    ],
)
def test_warehouse_fields_of_layout_files_are_typed(data, message):
    with pytest.raises(LayoutError) as info:
        layout_from_dict(data, "w.toml")
    assert str(info.value) == f"w.toml: {message}"


def test_warehouse_validate_uses_the_same_rules():
    with pytest.raises(LayoutError, match=r"^field 'group_cols' = 0: expected an integer >= 1$"):
        WarehouseConfig(group_cols=0).validate()


def test_layout_errors_stay_one_line_when_they_quote_an_odd_name():
    with pytest.raises(LayoutError) as info:
        layout_from_dict({"name": "two\nlines", "rows": ["S"]}, "w.toml")
    assert str(info.value) == "w.toml: layout 'two\\nlines' has no free cell"
