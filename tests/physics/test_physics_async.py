"""Asynchronous physics: AGVs decide when their own move ends, kept apart by safety and reservations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agvsim.actors import make_actor
from agvsim.episode import FleetView, Stop, make_world, run_episodes
from agvsim.grid import GridConfig, GridCore
from agvsim.layout import Layout
from agvsim.moves import Move
from agvsim.physics.asynchronous import ASYNC_METRICS, AsyncConfig, AsyncPhysicsCore
from agvsim.physics.world import PHYSICAL_METRICS, PhysicsCore
from agvsim.typed import ConfigError

W, N, S, WE, E = Move.WAIT, Move.NORTH, Move.SOUTH, Move.WEST, Move.EAST
SMALL = Layout.preset("small")  # row 3 is an aisle; column 4 a one-wide corridor through the shelves
CHECKPOINT = Path(__file__).resolve().parents[2] / "assets" / "checkpoints" / "generalist-5agv-lstm.pt"


def world(n_agvs: int = 2, **execution) -> AsyncPhysicsCore:
    core = AsyncPhysicsCore(
        SMALL, GridConfig(n_agvs=n_agvs, max_steps=40), execution=AsyncConfig(**execution)
    )
    core.reset(seed=0)
    return core


def place(core: AsyncPhysicsCore, cells, headings, targets) -> None:
    """Put the AGVs on ``cells`` ((row, col)) facing ``headings`` (radians), on duty for ``targets``."""
    flat = np.array([SMALL.cell(r, c) for r, c in cells])
    core.pos[0] = flat
    core.phase[0] = 1  # on duty, so they are counted and can deadlock
    core.target[0] = [SMALL.cell(r, c) for r, c in targets]
    core.driver.reset(flat, np.asarray(headings, dtype=np.float64))
    core.last_dir[0] = [{0.0: E, np.pi: WE, np.pi / 2: N, -np.pi / 2: S}[h] for h in headings]
    core._anchor[:] = core.driver.poses()[0]
    if core.reservations is not None:
        core.reservations.reset(flat)


def drive(core: AsyncPhysicsCore, moves, steps: int, watch=None) -> None:
    """Step ``steps`` times, every ready AGV taking its entry of ``moves``."""
    for _ in range(steps):
        core.step(np.array([moves]))
        if watch is not None:
            watch(core)


def test_a_turn_takes_longer_than_a_straight_move_so_agvs_fall_out_of_step():
    core = world()
    place(core, [(3, 1), (3, 6)], [0.0, 0.0], [(0, 7), (0, 1)])  # both face east
    core.step(np.array([[E, WE]]))  # straight on, and a half turn before driving
    np.testing.assert_array_equal(core.ready[0], [True, False])  # only the straight move has ended
    assert core.counters["path_length"][0].tolist() == [1.0, 0.0]  # the other is not counted yet
    while not core.ready[0, 1]:
        core.step(np.array([[W, W]]))
    straight, turn = (next(m.seconds for m in core.moves if m.agv == i) for i in (0, 1))
    assert turn > straight + 1.0  # a half turn at 1.5 rad/s takes over two seconds
    assert core.pos[0].tolist() == [SMALL.cell(3, 2), SMALL.cell(3, 5)]
    assert core.counters["turns"][0].tolist() == [0, 2]


def test_the_safety_layer_stops_an_agv_driven_straight_at_another():
    core = world()
    place(core, [(3, 1), (3, 3)], [0.0, 0.0], [(3, 7), (3, 3)])
    drive(core, [E, W], 12)  # AGV 0 keeps driving east, into the cell AGV 1 stands on
    m = core.episode_metrics()
    assert m["contacts_agv"][0] == 0 and m["safety_stops"][0] >= 1
    assert core.driver.cells()[0] == SMALL.cell(3, 2)  # it stopped short, in its own cell
    assert core.counters["conflicts"][0, 0] >= 1  # the move that never arrived counts as refused


def test_reservation_lets_only_one_of_two_agvs_into_a_cell():
    core = world(safety="reservation")
    place(core, [(3, 3), (2, 4)], [0.0, -np.pi / 2], [(3, 7), (6, 4)])  # (3, 4) is wanted by both
    both = []

    def watch(c):
        both.append(len(set(c.driver.cells().tolist())) < 2)

    drive(core, [E, S], 1, watch)
    assert core.reservations.holder[SMALL.cell(3, 4)] == 0  # the lower index got the token
    drive(core, [W, S], 6, watch)
    m = core.episode_metrics()
    assert m["contacts_agv"][0] == 0 and m["reservation_waits"][0] >= 1 and not any(both)
    assert core.moves[0].agv == 0 and core.moves[0].reached  # AGV 0 went first, AGV 1 waited


@pytest.mark.slow
def test_a_head_on_meeting_in_a_one_wide_corridor_is_a_deadlock():
    core = world(deadlock_s=6.0, give_up_s=0)  # they wait for ever (until their moves time out)
    place(core, [(1, 4), (3, 4)], [-np.pi / 2, np.pi / 2], [(6, 4), (0, 4)])  # facing each other
    drive(core, [S, N], 8)
    m = core.episode_metrics()
    assert m["deadlocks"][0] == 2 and m["contacts_agv"][0] == 0
    assert m["timeouts"][0] >= 2 and core.data.time >= 6.0


@pytest.mark.slow
@pytest.mark.parametrize("execution", ["async", "async-reserve"])
def test_shortest_path_runs_through_the_runner_with_every_metric_and_the_same_bytes_twice(execution):
    cfg = GridConfig(n_agvs=2, max_steps=8)
    runs = [
        run_episodes(
            make_world("physics", SMALL, cfg, execution=execution), make_actor("shortest-path", SMALL, cfg)
        )
        for _ in range(2)
    ]
    first = runs[0].metrics[0]
    for name in (*ASYNC_METRICS, *PHYSICAL_METRICS, "tasks_done", "delivery_time"):
        assert name in first, name
    assert first["decisions"] <= 2 * 8 and first["sim_time"] > 0
    assert repr(first) == repr(runs[1].metrics[0])


@pytest.mark.slow
def test_lockstep_physics_measures_delivery_time_too():
    cfg = GridConfig(n_agvs=2, max_steps=30)
    core = make_world("physics", SMALL, cfg)
    m = run_episodes(core, make_actor("shortest-path", SMALL, cfg)).metrics[0]
    assert m["tasks_done"] >= 1
    assert m["delivery_time_measured"] > 0 and len(core.deliveries) == m["tasks_done"]


def test_grid_and_lockstep_worlds_have_every_agv_ready():
    for core in (GridCore(SMALL, GridConfig(n_agvs=2)), PhysicsCore(SMALL, GridConfig(n_agvs=2))):
        core.reset(seed=0)
        assert FleetView(core).ready.all() and FleetView(core).ready.shape == (1, 2)


def test_the_shipped_checkpoint_runs_in_async_physics_and_only_ready_windows_move():
    from agvsim.rl.actor import CheckpointActor

    actor = CheckpointActor.load(CHECKPOINT)
    core = make_world("physics", actor.layout, actor.cfg.grid, execution="async-reserve")
    m = run_episodes(core, actor, stop=Stop(steps=4)).metrics[0]
    assert m["decisions"] >= 5 and m["contacts_agv"] == 0
    before = actor._step.window.buffer.copy()
    view = FleetView(core)
    obs, mask = core.observe()
    actor.act(obs + 1.0, mask, view)
    after = actor._step.window.buffer
    ready = core.ready[0]
    assert not ready.all()
    np.testing.assert_array_equal(after[0, ~ready], before[0, ~ready])
    np.testing.assert_array_equal(after[0, ready, -1], obs[0, ready] + 1.0)


def test_bad_execution_settings_are_named():
    with pytest.raises(ValueError, match="execution must be one of lockstep, async, async-reserve"):
        make_world("physics", SMALL, GridConfig(n_agvs=2), execution="asynch")
    with pytest.raises(ConfigError, match="safety"):
        AsyncConfig(safety="none")
    with pytest.raises(ConfigError, match="deadlock_s"):
        AsyncConfig(deadlock_s=0)


def test_a_cell_another_agv_is_driving_into_looks_occupied_to_the_others():
    seen = {}
    for claims in (True, False):
        core = world(claims_occupy=claims, wait_s=0.5)
        place(core, [(3, 3), (2, 4)], [0.0, -np.pi / 2], [(3, 7), (6, 4)])
        core.step(np.array([[E, W]]))  # AGV 1's short wait ends while AGV 0 drives into (3, 4)
        assert core.ready[0].tolist() == [False, True] and core.driver.cells()[0] == SMALL.cell(3, 3)
        _, mask = core.observe()
        seen[claims] = int(mask[0, 1, S])
    assert seen == {True: 0, False: 1}  # only the claim rule masks the move into AGV 0's target


def test_a_reserved_cell_is_masked_and_a_move_waiting_for_it_gives_up():
    core = world(safety="reservation", give_up_s=2.0)
    place(core, [(3, 4), (3, 3)], [0.0, 0.0], [(3, 4), (3, 7)])  # AGV 0 stands where AGV 1 wants to go
    while not core.ready[0, 1] or not core.moves or core.moves[-1].agv != 1:
        core.step(np.array([[W, E]]))
    last = core.moves[-1]
    assert not last.reached and 2.0 - 1e-6 <= last.seconds < 2.5  # gave up at 2 s, long before 8 s
    assert core.give_ups.tolist() == [0, 1] and core.episode_metrics()["timeouts"][0] == 0
    assert core.observe()[1][0, 1, E] == 0  # it asks again with the held cell masked
    assert core.driver.cells()[1] == SMALL.cell(3, 3) and core.counters["conflicts"][0, 1] == 1


def test_of_two_agvs_waiting_for_each_others_cells_the_higher_index_yields_at_once():
    core = world(safety="reservation", give_up_s=0)
    place(core, [(3, 3), (3, 4)], [0.0, np.pi], [(3, 7), (3, 0)])  # head-on, each on the other's path
    core.step(np.array([[E, WE]]))
    assert core.ready[0].tolist() == [False, True] and core.give_ups.tolist() == [0, 1]
    assert core.moves[-1].agv == 1 and core.moves[-1].seconds < 0.1


def test_wait_cycles_are_found_and_only_their_highest_member_yields():
    from agvsim.physics.reservation import ReservationTable

    table = ReservationTable(SMALL, 6, 1.0, 0.4)
    cells = np.array([SMALL.cell(3, c) for c in range(6)])
    table.reset(cells)
    # 0 -> 1 -> 2 -> 0 is a cycle; 3 waits for 0 (a chain into it); 4 <-> 5 a second cycle.
    want = cells[[1, 2, 0, 0, 5, 4]]
    wanting = np.ones(6, dtype=bool)
    assert table.cycle_yielders(wanting, want).tolist() == [False, False, True, False, False, True]
    wanting[1] = False  # 1 no longer waits: the first cycle is broken
    assert table.cycle_yielders(wanting, want).tolist() == [False] * 5 + [True]
    wanting[4] = False
    assert not table.cycle_yielders(wanting, want).any()


def test_the_protective_field_stops_two_agvs_converging_on_a_junction_from_the_side():
    contacts = {}
    for field in (False, True):
        core = world(protective_field=field)
        place(core, [(3, 3), (2, 4)], [0.0, -np.pi / 2], [(3, 7), (6, 4)])  # both enter (3, 4) at once
        while core.data.time < 6.0 and not core.ended[0]:
            core.step(np.array([[E, S]]))
        m = core.episode_metrics()
        contacts[field] = m["contacts_agv"][0]
        if field:
            assert m["safety_stops"][0] >= 1 and core.give_ups.sum() >= 1
    assert contacts[False] > 0 and contacts[True] == 0  # the ray ahead alone lets them collide


def test_a_reused_world_starts_each_episode_as_a_fresh_one_does():
    """The first observation of an episode must not see the claims of the last episode's moves."""
    from agvsim.episode import make_world
    from agvsim.grid import GridConfig
    from agvsim.layout import resolve_layout

    layout, cfg = resolve_layout("small"), GridConfig(n_agvs=2, max_steps=3)
    used = make_world("physics", layout, cfg, execution="async-reserve")
    used.reset(seed=77)
    used.step(np.array([[3, 1]]))  # moves still running when the episode is cut short
    first = used.reset(seed=77, first_episode=1)
    new = make_world("physics", layout, cfg, execution="async-reserve")
    fresh = new.reset(seed=77, first_episode=1)
    assert np.array_equal(first[0], fresh[0]) and np.array_equal(first[1], fresh[1])
    assert np.array_equal(used.occupant, new.occupant)  # what every observation of the episode reads
