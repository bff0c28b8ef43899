"""Scripted, exact tests of the batched grid world (agvsim.grid.core.GridCore).

Every scenario uses a tiny hand-drawn layout and places the AGVs by hand (see :func:`place`),
so positions, rewards and metrics can be checked against values worked out on paper.
"""

from __future__ import annotations

import numpy as np
import pytest

from agvsim.grid import GridConfig, GridCore
from agvsim.grid.core import IDLE, LEG1, LEG2, PARK, EventError
from agvsim.layout import Layout, LayoutError
from agvsim.moves import N_MOVES, Move
from agvsim.reward import TERMS
from agvsim.tasks import INBOUND, TaskConfig, TaskError

W, N, S, WE, E = Move.WAIT, Move.NORTH, Move.SOUTH, Move.WEST, Move.EAST

# One shelf at (1, 2) picked from (0, 2); one output point at (0, 0).
REWARD_ROWS = (
    "O....",
    "..S..",
    ".....",
)
# One shelf in the corner, picked from (1, 0), out of the way of the conflict scenarios.
CONFLICT_ROWS = (
    "S....",
    ".....",
    "....O",
)
# One shelf picked from (0, 2); output 0 at (0, 0) is 2 moves away, output 1 at (0, 6) is 4.
IO_ROWS = (
    "O.....O",
    "..S....",
    ".......",
)


# ---------------------------------------------------------------------- helpers
def act(core: GridCore, *moves):
    """Step env 0 of a single-env core with one move per AGV."""
    return core.step(np.array([[int(m) for m in moves]], dtype=np.int64))


def cell(core: GridCore, r: int, c: int) -> int:
    return core.layout.cell(r, c)


def terms_of(res, env: int = 0, agv: int = 0) -> tuple[float, ...]:
    return tuple(float(res.terms[name][env, agv]) for name in TERMS)


def greedy(core: GridCore, mask: np.ndarray, rng: np.random.Generator, eps: float = 0.1) -> np.ndarray:
    """The unmasked move that minimises the path distance to the target (ties: lowest ``Move``),
    or with probability ``eps`` a random unmasked move (breaks deadlocks)."""
    layout = core.layout
    nxt = layout.next_cell[core.pos]  # [E, N, 5]
    slot = layout.target_slot[core.target][..., None]
    dist = np.where(mask.astype(bool), layout.path_dist[slot, nxt].astype(np.float64), np.inf)
    a = dist.argmin(axis=-1)
    random_move = (rng.random(mask.shape) * mask).argmax(axis=-1)
    return np.where(rng.random(a.shape) < eps, random_move, a)


def check_accounting(core: GridCore) -> None:
    for env in range(core.n_envs):
        acc = core.task_accounting(env)
        assert acc["created"] == acc["queued"] + acc["in_progress"] + acc["done"], acc


# ---------------------------------------------------------------------- reward terms and metrics
# (move, cell after, r_d, r_g, r_w, r_t, r_o), worked out by hand from (2, 4) towards the pick
# cell (0, 2), then the output point (0, 0), then the parking cell (2, 0): the nearest cell that
# touches neither the shelf nor the output point ((0, 1) and (1, 0) would block the output).
REWARD_SCRIPT = [
    (N, (1, 4), 0, 5, 0, -1, 0),  # closer to (0, 2)
    (WE, (1, 3), 0, 5, 0, -1, 0),  # closer; a quarter turn
    (WE, (1, 3), 0, 0, 0, -1, -2),  # into the shelf: refused, distance unchanged
    (W, (1, 3), 0, 0, -1, -1, 0),  # wait
    (E, (1, 4), 0, -5, 0, -1, 0),  # farther; a reversal (2 quarter turns)
    (N, (0, 4), 0, 5, 0, -1, 0),  # closer; a quarter turn
    (N, (0, 4), 0, 0, 0, -1, -2),  # off the north edge: refused
    (WE, (0, 3), 0, 5, 0, -1, 0),  # closer; a quarter turn
    (WE, (0, 2), 5, 5, 0, -1, 0),  # reaches the pick cell; the target becomes the output (0, 0)
    (WE, (0, 1), 0, 5, 0, -1, 0),  # closer to (0, 0)
    (S, (1, 1), 0, -5, 0, -1, 0),  # farther; a quarter turn
    (N, (0, 1), 0, 5, 0, -1, 0),  # closer; a reversal
    (WE, (0, 0), 5, 5, 0, -1, 0),  # reaches the output point; a quarter turn; now parks at (0, 1)
    (W, (0, 0), 0, 0, -1, -1, 0),  # wait (still on duty while parking)
    (S, (1, 0), 0, 5, 0, -1, 0),  # closer to (2, 0); a quarter turn
    (S, (2, 0), 0, 5, 0, -1, 0),  # parks (no r_d for parking)
]
REWARD_PHASES = [LEG1] * 8 + [LEG2] * 4 + [PARK] * 3 + [IDLE]


def test_reward_terms_and_metrics_of_a_scripted_task(make_core, place):
    core = make_core(REWARD_ROWS, n_agvs=1, cell_size=2.0, speed=0.5, turn_time=1.5)
    layout = core.layout
    assert layout.n_shelves == 1 and layout.pick_cell[0] == cell(core, 0, 2)
    place(core, 0, [(2, 4)])
    assert core.phase[0, 0] == LEG1 and core.target[0, 0] == cell(core, 0, 2)

    for k, ((move, rc, *expected), phase) in enumerate(zip(REWARD_SCRIPT, REWARD_PHASES, strict=True)):
        res = act(core, move)
        assert core.pos[0, 0] == cell(core, *rc), f"step {k + 1}"
        assert terms_of(res) == tuple(float(x) for x in expected), f"step {k + 1}"
        assert res.reward[0, 0] == pytest.approx(sum(expected)), f"step {k + 1}"
        assert res.reward.dtype == np.float32
        np.testing.assert_array_equal(res.reward, sum(res.terms[t] for t in TERMS))
        assert core.phase[0, 0] == phase, f"step {k + 1}"
        last = k == len(REWARD_SCRIPT) - 1
        assert bool(res.agent_done[0, 0]) == last and bool(res.terminated[0]) == last
        assert not res.truncated[0]
        if k == 8:
            assert core.target[0, 0] == cell(core, 0, 0) and core.target_io[0, 0] == 0
        if k == 12:
            assert core.target[0, 0] == cell(core, 2, 0)  # the nearest parking cell

    np.testing.assert_array_equal(res.mask[0, 0], [1, 0, 0, 0, 0])  # finished
    np.testing.assert_array_equal(res.final_envs, [0])
    moves, quarter_turns, steps = 12, 10, 16
    expected = {
        "path_length": moves * 2.0,
        "waits": 2,
        "turns": quarter_turns,
        "conflicts": 0,
        "obstacle_hits": 2,
        "tasks_done": 1,
        # assignment (reset) .. drop-off (step 13): 13 steps of 2 m at 0.5 m/s, 9 quarter turns
        "delivery_time": 13 * 4.0 + 9 * 1.5,
        "duty_steps": steps,
        "route_time": steps * 4.0 + quarter_turns * 1.5,
        "steps": steps,
        "r_d": 10,
        "r_g": 40,
        "r_w": -2,
        "r_t": -16,
        "r_o": -4,
        "reward": 28,
    }
    for metrics in (res.final, core.episode_metrics([0])):
        got = {k: float(metrics[k][0]) for k in expected}
        assert got == pytest.approx(expected), got
    per_agv = core.agent_metrics(0)
    assert per_agv["turns"][0] == quarter_turns and per_agv["tasks_done"][0] == 1

    res = act(core, E)  # a finished AGV stays put and earns nothing
    assert core.pos[0, 0] == cell(core, 2, 0)
    assert terms_of(res) == (0.0,) * 5


def test_path_progress_uses_shortest_path(make_core, place):
    # From (2, 1) east to (2, 2), under the shelf, the pick cell (0, 2) gets closer in a straight
    # line (sqrt 5 -> 2) but farther along the aisles (3 -> 4 moves).
    for progress, r_g in (("euclidean", 5.0), ("path", -5.0)):
        core = make_core(REWARD_ROWS, n_agvs=1, progress=progress)
        place(core, 0, [(2, 1)])
        res = act(core, E)
        assert core.pos[0, 0] == cell(core, 2, 2)
        assert res.terms["r_g"][0, 0] == r_g, progress


# ---------------------------------------------------------------------- conflict rule
@pytest.mark.parametrize("t0", [0, 1, 2, 3])
def test_vertex_conflict_higher_rotating_priority_moves(make_core, place, t0):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    place(core, 0, [(0, 1), (0, 3)])
    for _ in range(t0):
        act(core, W, W)
    assert core.t[0] == t0
    res = act(core, E, WE)  # both into (0, 2)
    winner, loser = t0 % 2, 1 - t0 % 2
    start = [cell(core, 0, 1), cell(core, 0, 3)]
    assert core.pos[0, winner] == cell(core, 0, 2)
    assert core.pos[0, loser] == start[loser]
    assert res.terms["r_o"][0, winner] == 0 and res.terms["r_o"][0, loser] == -2
    counters = core.agent_metrics(0)
    assert counters["conflicts"][loser] == 1 and counters["conflicts"][winner] == 0
    assert counters["obstacle_hits"].sum() == 0


@pytest.mark.parametrize("t0", range(6))
def test_rotating_priority_of_three_claimants(make_core, place, t0):
    core = make_core(CONFLICT_ROWS, n_agvs=3)
    start = [(0, 2), (1, 3), (2, 2)]
    place(core, 0, start)
    core.t[0] = t0  # priority depends on t only
    res = act(core, S, WE, N)  # all three into (1, 2)
    winner = t0 % 3
    for i in range(3):
        expect = (1, 2) if i == winner else start[i]
        assert core.pos[0, i] == cell(core, *expect), (t0, i)
        assert res.terms["r_o"][0, i] == (0 if i == winner else -2)


@pytest.mark.parametrize(("t0", "moved"), [(0, (0,)), (1, (1, 2)), (2, (0,)), (3, (0,)), (4, (1, 2))])
def test_loser_of_a_vertex_conflict_blocks_its_follower(make_core, place, t0, moved):
    # A (0, 1) east and B (1, 2) north both claim (0, 2); C (2, 2) follows B.
    core = make_core(CONFLICT_ROWS, n_agvs=3)
    start = [(0, 1), (1, 2), (2, 2)]
    after = [(0, 2), (0, 2), (1, 2)]
    place(core, 0, start)
    core.t[0] = t0
    res = act(core, E, N, N)
    for i in range(3):
        assert core.pos[0, i] == cell(core, *(after[i] if i in moved else start[i])), (t0, i)
        assert res.terms["r_o"][0, i] == (0 if i in moved else -2)


def test_swap_conflict_refuses_both(make_core, place):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    place(core, 0, [(0, 1), (0, 2)])
    res = act(core, E, WE)
    assert core.pos[0].tolist() == [cell(core, 0, 1), cell(core, 0, 2)]
    np.testing.assert_array_equal(res.terms["r_o"][0], [-2, -2])
    np.testing.assert_array_equal(core.agent_metrics(0)["conflicts"], [1, 1])
    np.testing.assert_array_equal(core.agent_metrics(0)["obstacle_hits"], [0, 0])


def test_vertical_swap_conflict_refuses_both(make_core, place):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    place(core, 0, [(1, 3), (2, 3)])
    res = act(core, S, N)
    assert core.pos[0].tolist() == [cell(core, 1, 3), cell(core, 2, 3)]
    np.testing.assert_array_equal(res.terms["r_o"][0], [-2, -2])


def test_move_into_a_waiting_agv_is_refused(make_core, place):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    place(core, 0, [(0, 1), (0, 2)])
    res = act(core, E, W)
    assert core.pos[0].tolist() == [cell(core, 0, 1), cell(core, 0, 2)]
    assert terms_of(res, agv=0)[4] == -2
    assert terms_of(res, agv=1) == (0.0, 0.0, -1.0, -1.0, 0.0)  # it waited, nothing ran into it


def test_following_an_agv_that_leaves_is_allowed(make_core, place):
    core = make_core(CONFLICT_ROWS, n_agvs=3, action_masks=False)
    place(core, 0, [(0, 1), (0, 2), (0, 3)])
    _, mask = core.observe()
    assert mask[0, 0, E] == 1  # masks off: the occupied cell ahead is not masked
    res = act(core, E, E, E)
    assert core.pos[0].tolist() == [cell(core, 0, 2), cell(core, 0, 3), cell(core, 0, 4)]
    np.testing.assert_array_equal(res.terms["r_o"][0], [0, 0, 0])
    assert core.agent_metrics(0)["conflicts"].sum() == 0


def test_rotation_around_a_square_is_allowed(make_core, place):
    core = make_core(CONFLICT_ROWS, n_agvs=4, action_masks=False)
    place(core, 0, [(0, 2), (0, 3), (1, 3), (1, 2)])
    act(core, E, S, WE, N)  # each into the next one's cell, clockwise
    assert core.pos[0].tolist() == [cell(core, *rc) for rc in [(0, 3), (1, 3), (1, 2), (0, 2)]]


def test_chain_behind_a_blocked_agv_is_refused(make_core, place):
    core = make_core(CONFLICT_ROWS, n_agvs=3, action_masks=False)
    start = [(0, 2), (0, 3), (0, 4)]
    place(core, 0, start)
    res = act(core, E, E, E)  # C runs into the east edge, B into C, A into B
    assert core.pos[0].tolist() == [cell(core, *rc) for rc in start]
    np.testing.assert_array_equal(res.terms["r_o"][0], [-2, -2, -2])
    counters = core.agent_metrics(0)
    np.testing.assert_array_equal(counters["conflicts"], [1, 1, 0])
    np.testing.assert_array_equal(counters["obstacle_hits"], [0, 0, 1])


def test_chain_behind_a_waiting_agv_is_refused(make_core, place):
    core = make_core(CONFLICT_ROWS, n_agvs=3, action_masks=False)
    start = [(2, 1), (2, 2), (2, 3)]
    place(core, 0, start)
    res = act(core, E, E, W)
    assert core.pos[0].tolist() == [cell(core, *rc) for rc in start]
    np.testing.assert_array_equal(res.terms["r_o"][0], [-2, -2, 0])


# ---------------------------------------------------------------------- masks
def test_masks_remove_shelves_edges_and_occupied_cells(make_core, place):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    place(core, 0, [(0, 1), (0, 2)])
    _, mask = core.observe()
    assert mask.dtype == np.int8 and mask.shape == (1, 2, N_MOVES)
    # AGV 0: north edge, south free, west shelf, east occupied.
    np.testing.assert_array_equal(mask[0, 0], [1, 0, 1, 0, 0])
    # AGV 1: north edge, south free, west occupied, east free.
    np.testing.assert_array_equal(mask[0, 1], [1, 0, 1, 0, 1])


def test_failed_agv_mask_and_masks_off(make_core, place):
    for masks in (True, False):
        core = make_core(CONFLICT_ROWS, n_agvs=2, action_masks=masks)
        place(core, 0, [(0, 1), (0, 2)])
        core.fail_agv(0, 1)
        _, mask = core.observe()
        np.testing.assert_array_equal(mask[0, 1], [1, 0, 0, 0, 0])
        np.testing.assert_array_equal(mask[0, 0], [1, 0, 1, 0, 0] if masks else [1] * 5)


def test_one_way_masks_moves_against_the_flow(make_core, place):
    oneway, twoway = Layout.preset("paper-oneway"), Layout.preset("paper")
    for layout, expect in ((oneway, [1, 0, 0, 0, 1]), (twoway, [1, 0, 0, 1, 1])):
        core = make_core(layout, seed=None, n_agvs=1)
        core.reset(seed=0)
        place(core, 0, [(0, 5)])  # top lane of the one-way ring runs east
        _, mask = core.observe()
        np.testing.assert_array_equal(mask[0, 0], expect, err_msg=layout.name)


def test_one_way_masks_match_the_move_table_everywhere(make_core, place):
    layout = Layout.preset("paper-oneway")
    cells = layout.free_cells
    core = make_core(layout, n_envs=len(cells), seed=None, n_agvs=1)
    core.reset(seed=0)
    for env, c in enumerate(cells):
        place(core, env, [divmod(int(c), layout.width)])
    _, mask = core.observe()
    expect = (layout.next_cell[cells] != cells[:, None]).astype(np.int8)
    expect[:, 0] = 1
    np.testing.assert_array_equal(mask[:, 0], expect)
    # Somewhere a free, in-grid neighbour is masked only because of the flow.
    free_neighbour = np.zeros_like(expect, dtype=bool)
    for k, (dr, dc) in enumerate([(-1, 0), (1, 0), (0, -1), (0, 1)], start=1):
        r, c = divmod(cells, layout.width)
        rr, cc = r + dr, c + dc
        inside = (rr >= 0) & (rr < layout.height) & (cc >= 0) & (cc < layout.width)
        nb = np.where(inside, rr * layout.width + cc, 0)
        free_neighbour[:, k] = inside & layout.passable[nb]
    against_flow = free_neighbour & (expect == 0)
    assert against_flow[:, 1:].sum() >= len(cells) // 2


# ---------------------------------------------------------------------- observations
def _diag(layout: Layout) -> float:
    return float(np.hypot(layout.height - 1, layout.width - 1))


def test_observation_parts(make_core):
    layout = Layout.preset("small")
    core = make_core(layout, n_envs=3, seed=None, n_agvs=5)
    core.reset(seed=3)
    obs, mask = core.observe()
    spec = core.spec
    assert obs.shape == (3, 5, spec.dim) and obs.dtype == np.float32
    covered = np.concatenate([np.arange(spec.dim)[s] for s in spec.slices.values()])
    np.testing.assert_array_equal(covered, np.arange(spec.dim))  # a partition, in order
    assert list(spec.slices) == ["info_p", "info_o", "info_d", "info_s"]
    sl = spec.slices
    H, Wd = layout.height - 1, layout.width - 1
    r, c = np.divmod(core.pos, layout.width)
    tr, tc = np.divmod(core.target, layout.width)
    expected_p = np.stack([r / H, c / Wd, tr / H, tc / Wd], axis=-1)
    np.testing.assert_allclose(obs[..., sl["info_p"]], expected_p, rtol=1e-6)
    np.testing.assert_array_equal(obs[..., sl["info_o"]], 1 - mask[..., 1:])
    nr, nc = np.divmod(layout.next_cell[core.pos], layout.width)  # [E, N, 5]
    expected_d = np.hypot(nr - tr[..., None], nc - tc[..., None]) / _diag(layout)
    np.testing.assert_allclose(obs[..., sl["info_d"]], expected_d, rtol=1e-5, atol=1e-6)
    assert obs[..., sl["info_s"]].shape[-1] == 4
    for e in range(3):
        for i in range(5):
            others = [j for j in range(5) if j != i]
            d = np.hypot(r[e, i] - r[e, others], c[e, i] - c[e, others]) / _diag(layout)
            np.testing.assert_allclose(obs[e, i, sl["info_s"]], d, rtol=1e-5, atol=1e-6)


def test_info_d_of_a_blocked_move_is_the_current_cell(make_core, place):
    core = make_core(REWARD_ROWS, n_agvs=1)
    place(core, 0, [(1, 3)])  # west is the shelf, target (0, 2)
    obs, _ = core.observe()
    d = obs[0, 0, core.spec.slices["info_d"]]
    diag = _diag(core.layout)
    expect = [np.hypot(1, 1), np.hypot(0, 1), np.hypot(2, 1), np.hypot(1, 1), np.hypot(1, 2)]
    np.testing.assert_allclose(d, np.array(expect) / diag, rtol=1e-6)


def test_info_s_lists_the_nearest_neighbours_sorted_in_large_fleets(make_core):
    layout = Layout.preset("small")
    core = make_core(layout, n_envs=2, seed=None, n_agvs=15, max_neighbours=4)
    core.reset(seed=5)
    obs, _ = core.observe()
    sl = core.spec.slices["info_s"]
    assert sl.stop - sl.start == 4
    r, c = np.divmod(core.pos, layout.width)
    for e in range(2):
        for i in range(15):
            others = [j for j in range(15) if j != i]
            d = np.sort(np.hypot(r[e, i] - r[e, others], c[e, i] - c[e, others]))[:4] / _diag(layout)
            np.testing.assert_allclose(obs[e, i, sl], d, rtol=1e-5, atol=1e-6)


def test_info_s_of_a_single_agv_is_padding(make_core):
    core = make_core(REWARD_ROWS, n_agvs=1)
    obs, _ = core.observe()
    np.testing.assert_array_equal(obs[0, 0, core.spec.slices["info_s"]], [1.0])


# ---------------------------------------------------------------------- events
def test_fail_agv_returns_its_task_to_an_idle_agv(make_core, place):
    # Two tasks, the second released much later: one AGV works, the other waits idle (not finished).
    core = make_core(CONFLICT_ROWS, n_agvs=2, tasks=TaskConfig(n_tasks=2, batch_size=1, batch_interval=1000))
    working = np.flatnonzero(core.phase[0] == LEG1)
    assert len(working) == 1
    w = int(working[0])
    j = 1 - w
    cells = [None, None]
    cells[w], cells[j] = (0, 2), (0, 1)
    place(core, 0, cells)
    tid = int(core.task["task_id"][0, w])
    assert core.task_accounting(0) == {"created": 2, "queued": 1, "in_progress": 1, "done": 0, "blocked": 0}

    core.fail_agv(0, w)
    core.fail_agv(0, w)  # failing twice changes nothing
    assert core.task_accounting(0) == {"created": 2, "queued": 2, "in_progress": 0, "done": 0, "blocked": 0}
    _, mask = core.observe()
    np.testing.assert_array_equal(mask[0, w], [1, 0, 0, 0, 0])
    assert mask[0, j, E] == 0  # nobody may enter the failed AGV's cell

    moves = [W, W]
    moves[w], moves[j] = N, E  # the failed AGV cannot move; the idle one runs into it
    res = act(core, *moves)
    assert core.pos[0, w] == cell(core, 0, 2) and core.pos[0, j] == cell(core, 0, 1)
    assert terms_of(res, agv=w) == (0.0,) * 5
    assert res.agent_done[0, w] and not res.agent_done[0, j] and not res.terminated[0]
    # The idle AGV took the returned task (same id) at the end of the step.
    assert core.phase[0, j] == LEG1 and int(core.task["task_id"][0, j]) == tid
    assert core.target[0, j] == core.layout.pick_cell[int(core.task["shelf"][0, j])]
    assert core.task_accounting(0) == {"created": 2, "queued": 1, "in_progress": 1, "done": 0, "blocked": 0}

    res = act(core, *moves)  # now on duty: running into the failed AGV costs r_o
    assert core.pos[0, j] == cell(core, 0, 1)
    assert res.terms["r_o"][0, j] == -2 and res.terms["r_o"][0, w] == 0
    assert core.agent_metrics(0)["conflicts"][j] == 1


def test_failing_every_agv_terminates_the_episode(make_core):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    core.fail_agv(0, 0)
    core.fail_agv(0, 1)
    res = act(core, E, E)
    assert res.terminated[0] and res.agent_done[0].all() and not res.truncated[0]
    np.testing.assert_array_equal(res.final_envs, [0])
    check_accounting(core)
    assert core.task_accounting(0)["queued"] == 2


def test_set_io_retargets_and_a_closed_point_is_never_reached(make_core, place):
    core = make_core(IO_ROWS, n_agvs=1)
    place(core, 0, [(0, 3)])
    res = act(core, WE)  # reaches the pick cell; heads to the nearer output 0
    assert res.terms["r_d"][0, 0] == 5 and core.phase[0, 0] == LEG2
    assert core.target[0, 0] == cell(core, 0, 0) and core.target_io[0, 0] == 0

    core.set_io(0, 0, False)
    res = act(core, E)  # retargeted before the step: east is now progress
    assert core.target[0, 0] == cell(core, 0, 6) and core.target_io[0, 0] == 1
    assert res.terms["r_g"][0, 0] == 5

    act(core, E)  # at (0, 4): output 1 is 2 moves away, output 0 is 4
    core.set_io(0, 1, False)  # both closed: wait for a point at the nearest parking cell, (0, 4)
    assert core.io_wait[0, 0] and core.phase[0, 0] == LEG2 and core.target_io[0, 0] == -1
    assert core.target[0, 0] == cell(core, 0, 4)
    act(core, E)
    res = act(core, E)
    assert core.pos[0, 0] == cell(core, 0, 6)
    assert res.terms["r_d"][0, 0] == 0 and core.phase[0, 0] == LEG2  # closed: not reached
    res = act(core, W)
    assert res.terms["r_d"][0, 0] == 0 and core.phase[0, 0] == LEG2
    assert core.agent_metrics(0)["io_wait"][0] == 1 and core.agent_metrics(0)["io_wait_steps"][0] == 3

    core.set_io(0, 1, True)  # it heads for the reopened point at once: it stands on it
    assert not core.io_wait[0, 0] and core.target[0, 0] == cell(core, 0, 6) and core.target_io[0, 0] == 1
    res = act(core, W)
    assert res.terms["r_d"][0, 0] == 5 and core.phase[0, 0] == PARK
    assert core.task_accounting(0) == {"created": 1, "queued": 0, "in_progress": 0, "done": 1, "blocked": 0}


def test_closed_output_is_avoided_when_the_leg_starts(make_core, place):
    core = make_core(IO_ROWS, n_agvs=1)
    place(core, 0, [(0, 3)])
    core.set_io(0, 0, False)
    act(core, WE)
    assert core.phase[0, 0] == LEG2 and core.target[0, 0] == cell(core, 0, 6)


def test_insert_task_goes_to_an_idle_agv_in_lifelong_mode(make_core, place):
    # One AGV; the second task is released far in the future, so after the first it idles.
    cfg = {"tasks": TaskConfig(n_tasks=2, batch_size=1, batch_interval=10_000), "max_steps": 500}
    core = make_core(IO_ROWS, n_agvs=1, lifelong=True, **cfg)
    rng = np.random.default_rng(0)
    _, mask = core.observe()
    for _ in range(100):
        if core.phase[0, 0] == IDLE:
            break
        mask = core.step(greedy(core, mask, rng)).mask
    assert core.phase[0, 0] == IDLE and not core.frozen[0, 0]
    assert core.task_accounting(0) == {"created": 2, "queued": 1, "in_progress": 0, "done": 1, "blocked": 0}
    res = act(core, W)
    assert core.phase[0, 0] == IDLE and not res.agent_done[0, 0]  # idle, not finished

    core.insert_task(0, shelf=0, io=1)  # to the farther output on purpose
    assert core.task_accounting(0)["created"] == 3
    act(core, W)
    assert core.phase[0, 0] == LEG1 and core.target[0, 0] == cell(core, 0, 2)
    assert int(core.task["task_id"][0, 0]) == 2
    place(core, 0, [(0, 3)])
    act(core, WE)
    assert core.phase[0, 0] == LEG2 and core.target[0, 0] == cell(core, 0, 6)
    check_accounting(core)


def test_lifelong_agvs_keep_getting_tasks(make_core):
    layout = Layout.preset("small")
    core = make_core(layout, seed=None, n_agvs=4, lifelong=True, max_steps=300)
    _, mask = core.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(299):
        res = core.step(greedy(core, mask, rng))
        mask = res.mask
        assert not res.agent_done.any() and not res.terminated.any()
        check_accounting(core)
    res = core.step(greedy(core, mask, rng))
    assert res.truncated[0] and not res.terminated[0]
    done = res.final["tasks_done"][0]
    assert done > core.n_agvs, done  # more tasks than AGVs: they took new ones after parking
    assert done == core.task_accounting(0)["done"]
    assert np.isfinite(res.final["delivery_time"][0]) and res.final["delivery_time"][0] > 0


# ---------------------------------------------------------------------- assignment
def test_nearest_assignment_at_reset(make_core):
    layout = Layout.preset("small")
    tasks = TaskConfig(n_tasks=2, batch_size=1, batch_interval=1000, assignment="nearest")
    core = make_core(layout, seed=None, n_agvs=6, tasks=tasks)
    for seed in range(20):
        core.reset(seed=seed)
        (w,) = np.flatnonzero(core.phase[0] == LEG1)
        pick = layout.pick_cell[int(core.task["shelf"][0, w])]
        dist = layout.path_dist[layout.target_slot[pick], core.pos[0]]
        assert dist[w] == dist.min(), seed


@pytest.mark.parametrize("near", [1, 2])
def test_nearest_idle_agv_takes_an_inserted_task(make_core, place, near):
    tasks = TaskConfig(n_tasks=2, batch_size=1, batch_interval=1000, assignment="nearest")
    core = make_core(IO_ROWS, n_agvs=3, tasks=tasks)
    (w,) = np.flatnonzero(core.phase[0] == LEG1)
    idle = [i for i in range(3) if i != w]
    cells = [None] * 3
    cells[w] = (2, 0)
    near_agv = idle[near - 1]
    far_agv = idle[2 - near]
    cells[near_agv], cells[far_agv] = (1, 3), (2, 6)  # 2 and 6 moves from the pick cell (0, 2)
    place(core, 0, cells)
    core.insert_task(0, shelf=0)
    act(core, W, W, W)
    assert core.phase[0, near_agv] == LEG1 and core.phase[0, far_agv] == IDLE


# ---------------------------------------------------------------------- errors
def test_bad_actions_raise(make_core):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    with pytest.raises(ValueError, match=r"shape"):
        core.step(np.zeros((1, 3), dtype=np.int64))
    with pytest.raises(ValueError, match=r"shape"):
        core.step(np.zeros(2, dtype=np.int64))
    for bad in (5, -1, 99):
        with pytest.raises(ValueError, match=r"Move values 0\.\.4"):
            core.step(np.array([[0, bad]]))
    assert core.t[0] == 0  # nothing was stepped


def test_too_many_agvs_raise(make_core):
    layout = Layout.from_rows(list(CONFLICT_ROWS))  # 13 non-I/O free cells
    make_core(layout, seed=None, n_agvs=13)
    with pytest.raises(LayoutError, match=r"n_agvs=14"):
        make_core(layout, seed=None, n_agvs=14)


def test_bad_config_and_envs_raise(make_core):
    layout = Layout.from_rows(list(CONFLICT_ROWS))
    with pytest.raises(ValueError, match=r"n_envs"):
        make_core(layout, n_envs=0, seed=None, n_agvs=1)
    with pytest.raises(ValueError, match=r"'max_steps'"):
        make_core(layout, seed=None, max_steps=0)
    with pytest.raises(ValueError, match=r"'n_agvs'"):
        make_core(layout, seed=None, n_agvs=0)
    with pytest.raises(TaskError, match=r"input point"):
        make_core(layout, seed=None, n_agvs=1, tasks=TaskConfig(inbound_fraction=0.5))


def test_bad_event_arguments_raise(make_core):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    with pytest.raises(ValueError, match=r"env 1"):
        core.fail_agv(1, 0)
    with pytest.raises(ValueError, match=r"agv 2"):
        core.fail_agv(0, 2)
    with pytest.raises(ValueError, match=r"agv -1"):
        core.fail_agv(0, -1)
    with pytest.raises(ValueError, match=r"io 1"):
        core.set_io(0, 1, False)
    with pytest.raises(ValueError, match=r"env -1"):
        core.set_io(-1, 0, False)
    with pytest.raises(TaskError, match=r"shelf 1"):
        core.insert_task(0, shelf=1)
    with pytest.raises(TaskError, match=r"kind"):
        core.insert_task(0, shelf=0, kind=7)
    with pytest.raises(TaskError, match=r"io 0 is not an input point"):
        core.insert_task(0, shelf=0, kind=INBOUND, io=0)
    with pytest.raises(EventError, match=r"insert_task: io 3 is out of range 0\.\.0 \(env 0\)"):
        core.insert_task(0, shelf=0, io=3)
    with pytest.raises(TaskError, match=r"no input point"):
        core.insert_task(0, shelf=0, kind=INBOUND)
    with pytest.raises(ValueError, match=r"env 2"):
        core.insert_task(2, shelf=0)
    assert core.task_accounting(0)["created"] == 2  # nothing was added


# ---------------------------------------------------------------------- determinism and batching
def _state(core: GridCore) -> dict[str, np.ndarray]:
    out = {
        name: getattr(core, name).copy()
        for name in ("pos", "target", "target_io", "phase", "failed", "done", "last_dir", "t", "io_open")
    }
    out.update({f"task_{k}": v.copy() for k, v in core.task.items()})
    out.update({f"counter_{k}": v.copy() for k, v in core.counters.items()})
    out["returns"] = core.returns.copy()
    out["occupant"] = core.occupant.copy()
    return out


def _run(seed: int, actions: np.ndarray) -> tuple[dict, list]:
    core = GridCore(Layout.preset("small"), GridConfig(n_agvs=5, max_steps=30), n_envs=8, autoreset=True)
    obs, _ = core.reset(seed=seed)
    trace = [obs]
    for a in actions:
        res = core.step(a)
        trace += [res.obs, res.mask, res.reward, res.final_envs]
    return _state(core), trace


def test_same_seed_same_actions_same_episode():
    actions = np.random.default_rng(7).integers(0, N_MOVES, size=(200, 8, 5))
    s1, t1 = _run(11, actions)
    s2, t2 = _run(11, actions)
    for k in s1:
        np.testing.assert_array_equal(s1[k], s2[k], err_msg=k)
    assert len(t1) == len(t2)
    for x, y in zip(t1, t2, strict=True):
        np.testing.assert_array_equal(x, y)
    s3, _ = _run(12, actions)
    assert not np.array_equal(s1["pos"], s3["pos"])
    resets = sum(len(x) for x in t1[4::4])  # final_envs of every step
    assert resets >= 8 * 6  # every env auto-reset several times


def test_actions_in_one_env_do_not_move_another():
    layout = Layout.preset("small")
    cfg = GridConfig(n_agvs=5, max_steps=40)
    cores = [GridCore(layout, cfg, n_envs=3, autoreset=True) for _ in range(2)]
    for core in cores:
        core.reset(seed=4)
    rng = np.random.default_rng(0)
    compared, env1_differs = 0, False
    for _ in range(40):
        a = rng.integers(0, N_MOVES, size=(3, 5))
        b = a.copy()
        b[1] = rng.integers(0, N_MOVES, size=5)  # only env 1 differs
        before = [core.task["task_id"].copy() for core in cores]
        results = [core.step(x) for core, x in zip(cores, (a, b), strict=True)]
        # Positions of env 0 are decided before any assignment or reset of this step.
        np.testing.assert_array_equal(cores[0].pos[0], cores[1].pos[0])
        np.testing.assert_array_equal(results[0].terms["r_o"][0], results[1].terms["r_o"][0])
        compared += 1
        env1_differs |= not np.array_equal(cores[0].pos[1], cores[1].pos[1])
        assigned = any(
            not np.array_equal(before_ids, core.task["task_id"])
            for before_ids, core in zip(before, cores, strict=True)
        )
        if assigned or any(len(r.final_envs) for r in results):
            break  # the shared generator may now differ: stop comparing
    assert compared >= 10 and env1_differs


# ---------------------------------------------------------------------- regressions
def test_resetting_one_env_leaves_the_others_alone():
    cfg = GridConfig(n_agvs=3, lifelong=True, tasks=TaskConfig(n_tasks=1))
    core = GridCore(Layout.preset("small"), cfg, n_envs=2)
    core.reset(seed=0)
    before = {k: v[0].copy() for k, v in _state(core).items() if k not in ("occupant", "t", "io_open")}
    accounting = core.task_accounting(0)
    core.reset(envs=np.array([False, True]))
    after = {k: v[0].copy() for k, v in _state(core).items() if k not in ("occupant", "t", "io_open")}
    assert core.task_accounting(0) == accounting
    for k in before:
        np.testing.assert_array_equal(before[k], after[k], err_msg=k)


def test_auto_reset_of_one_env_leaves_the_others_alone():
    cfg = GridConfig(n_agvs=3, lifelong=True, tasks=TaskConfig(n_tasks=1))
    phases = []
    for end_env1 in (False, True):
        core = GridCore(Layout.preset("small"), cfg, n_envs=2, autoreset=True)
        core.reset(seed=0)
        if end_env1:  # every AGV of env 1 fails: it terminates this step and is auto-reset
            for agv in range(3):
                core.fail_agv(1, agv)
        res = core.step(np.zeros((2, 3), dtype=np.int64))
        assert list(res.final_envs) == ([1] if end_env1 else [])
        phases.append(core.phase[0].copy())
    np.testing.assert_array_equal(phases[0], phases[1])


def test_observe_after_set_io_shows_the_new_target(make_core, place):
    core = make_core(IO_ROWS, n_agvs=1)
    place(core, 0, [(0, 3)])
    act(core, WE)  # at the pick cell, heading to output 0
    core.set_io(0, 0, False)
    obs, _ = core.observe()
    target = obs[0, 0, core.spec.slices["info_p"]][2:]
    np.testing.assert_allclose(target, [0.0, 1.0])  # output 1 at (0, 6)


def test_an_agv_parking_where_another_breaks_down_picks_another_cell(make_core, place):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    place(core, 0, [(2, 0), (0, 3)])
    core.phase[0, 0] = PARK
    core.target[0, 0] = cell(core, 0, 3)  # heading to park where AGV 1 stands
    core.fail_agv(0, 1)
    assert core.target[0, 0] != cell(core, 0, 3)
    assert core.layout.passable[core.target[0, 0]]


def test_float_actions_and_bad_reset_masks_are_refused(make_core):
    core = make_core(CONFLICT_ROWS, n_agvs=2)
    with pytest.raises(ValueError, match="integers"):
        core.step(np.array([[1.7, 0.0]]))
    with pytest.raises(ValueError, match="boolean mask"):
        core.reset(envs=np.array([0]))
