"""Property tests of the batched grid world on random warehouses, fleets and action streams.

Each example builds a small procedural warehouse, a fleet and a batched ``GridCore`` with
auto-reset, then steps it with random actions (some ignoring the masks) and, optionally, random
events (AGV failures, inserted tasks, I/O points opening and closing). After every step the
invariants of the module docstring of :mod:`agvsim.grid.core` are checked against an
independent computation from the layout's move table.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agvsim.grid import GridConfig, GridCore
from agvsim.grid.core import IDLE
from agvsim.layout import Cell, Layout, WarehouseConfig
from agvsim.moves import N_MOVES
from agvsim.reward import TERMS
from agvsim.tasks import TaskConfig

WAIT = 0


@functools.cache
def build_layout(cfg: WarehouseConfig) -> Layout:
    return Layout.from_config(cfg)


def start_cells(layout: Layout) -> int:
    kind = layout.kind.reshape(-1)
    return int((kind[layout.free_cells] != Cell.IO).sum())


@st.composite
def worlds(draw):
    wcfg = WarehouseConfig(
        group_rows=draw(st.integers(1, 3)),
        group_cols=draw(st.integers(1, 3)),
        group_depth=draw(st.integers(1, 2)),
        group_width=draw(st.integers(1, 3)),
        aisle_width=draw(st.integers(1, 2)),
        border=draw(st.integers(1, 2)),
        one_way=draw(st.booleans()),
    )
    layout = build_layout(wcfg)
    n_agvs = draw(st.integers(1, min(8, start_cells(layout))))
    batch_size = draw(st.none() | st.integers(1, 4))
    tasks = TaskConfig(
        n_tasks=draw(st.none() | st.integers(1, 10)),
        batch_size=batch_size,
        batch_interval=draw(st.integers(0, 15)),
        assignment=draw(st.sampled_from(["random", "nearest"])),
    )
    config = GridConfig(
        n_agvs=n_agvs,
        max_steps=draw(st.integers(5, 40)),
        lifelong=draw(st.booleans()),
        action_masks=draw(st.booleans()),
        max_neighbours=draw(st.integers(1, 4)),
        progress=draw(st.sampled_from(["euclidean", "path"])),
        tasks=tasks,
    )
    return {
        "layout": layout,
        "config": config,
        "n_envs": draw(st.integers(1, 3)),
        "seed": draw(st.integers(0, 2**32 - 1)),
        "steps": draw(st.integers(30, 80)),
        "p_unmasked": draw(st.sampled_from([0.0, 0.3, 1.0])),
    }


# ---------------------------------------------------------------------- independent computations
def blocked_moves(layout: Layout, pos: np.ndarray) -> np.ndarray:
    """``[E, N, 4]`` True where a move is refused at the start of a step: static or occupied."""
    nxt = layout.next_cell[pos][..., 1:]  # [E, N, 4]
    static = nxt == pos[..., None]
    occupied = (nxt[:, :, :, None] == pos[:, None, None, :]).any(axis=-1)  # any AGV of the env there
    return static | occupied


def expected_mask(core: GridCore, pos: np.ndarray, frozen: np.ndarray) -> np.ndarray:
    mask = np.ones((*pos.shape, N_MOVES), dtype=np.int8)
    if core.config.action_masks:
        mask[..., 1:] = ~blocked_moves(core.layout, pos)
    mask[frozen] = (1, 0, 0, 0, 0)
    return mask


def check_observation(obs: np.ndarray, mask: np.ndarray, core: GridCore) -> None:
    assert obs.dtype == np.float32 and obs.shape == (core.n_envs, core.n_agvs, core.spec.dim)
    assert np.isfinite(obs).all()
    assert obs.min() >= 0.0 and obs.max() <= 1.5
    assert mask.dtype == np.int8 and mask.shape == (core.n_envs, core.n_agvs, N_MOVES)
    assert np.isin(mask, (0, 1)).all()
    assert (mask[..., 0] == 1).all()


def check_positions(core: GridCore) -> None:
    layout = core.layout
    assert layout.passable[core.pos].all()
    for e in range(core.n_envs):
        assert len(np.unique(core.pos[e])) == core.n_agvs, core.pos[e]
    # The occupancy grid agrees with the positions.
    occ = core.occupant.reshape(core.n_envs, -1)
    assert (occ >= 0).sum() == core.pos.size
    ids = np.arange(core.pos.size).reshape(core.pos.shape)
    np.testing.assert_array_equal(np.take_along_axis(occ, core.pos, axis=1), ids)


def check_accounting(core: GridCore) -> None:
    for e in range(core.n_envs):
        acc = core.task_accounting(e)
        assert acc["created"] == acc["queued"] + acc["in_progress"] + acc["done"], (e, acc)
        assert min(acc.values()) >= 0, acc


def check_step(core, a, pos0, phase0, frozen0, res, kept) -> None:
    """Invariants of one step; ``kept`` marks envs that were not reset at its end."""
    layout = core.layout
    terms = np.stack([res.terms[name] for name in TERMS])
    np.testing.assert_allclose(res.reward, terms.sum(axis=0), rtol=0, atol=1e-5)
    off_duty = phase0 == IDLE
    assert (terms[:, off_duty] == 0).all(), "an off-duty AGV earned a reward term"
    np.testing.assert_array_equal(res.terminated, res.agent_done.all(axis=1))

    a_eff = np.where(frozen0, WAIT, a)
    dest = layout.next_cell[pos0, a_eff]
    new = core.pos
    k = kept
    # Every AGV either stays or makes the move it asked for (a 4-neighbour or nothing).
    ok = (new == pos0) | (new == dest)
    assert ok[k].all(), "an AGV jumped"
    moved = new != pos0
    # No two AGVs swapped cells.
    swapped = (new[:, :, None] == pos0[:, None, :]) & (new[:, None, :] == pos0[:, :, None])
    swapped &= moved[:, :, None] & moved[:, None, :]
    assert not swapped[k].any(), "two AGVs passed through each other"
    # r_o == -2 exactly when an AGV on duty asked to move and stayed.
    asked_and_stayed = ~off_duty & (a_eff != WAIT) & ~moved
    np.testing.assert_array_equal(res.terms["r_o"][k], np.where(asked_and_stayed, -2.0, 0.0)[k])
    np.testing.assert_array_equal(res.terms["r_t"][k], np.where(off_duty, 0.0, -1.0)[k])
    np.testing.assert_array_equal(res.terms["r_w"][k], np.where(~off_duty & (a_eff == WAIT), -1.0, 0.0)[k])
    # A free cell (at the start of the step) that nobody else claims is entered.
    free = ~blocked_moves(layout, pos0)
    want = a_eff > 0
    chosen_free = want & np.take_along_axis(free, np.maximum(a_eff - 1, 0)[..., None], axis=-1)[..., 0]
    claims = (dest[:, :, None] == dest[:, None, :]) & (dest != pos0)[:, None, :]
    claims &= ~np.eye(core.n_agvs, dtype=bool)[None]
    uncontested = chosen_free & ~claims.any(axis=-1)
    assert (moved | ~uncontested)[k].all(), "an unmasked, uncontested move was refused"


def run(world: dict, events: bool) -> None:
    layout, config = world["layout"], world["config"]
    core = GridCore(layout, config, n_envs=world["n_envs"], autoreset=True)
    rng = np.random.default_rng(world["seed"])
    obs, mask = core.reset(seed=world["seed"])
    n_envs, n = core.n_envs, core.n_agvs
    for _ in range(world["steps"]):
        if events:
            for _ in range(rng.poisson(0.3)):
                env = int(rng.integers(n_envs))
                kind = rng.integers(3)
                if kind == 0:
                    core.fail_agv(env, int(rng.integers(n)))
                elif kind == 1:
                    outputs = np.flatnonzero(layout.io_is_output)
                    io = int(rng.choice(outputs)) if rng.random() < 0.5 else -1
                    core.insert_task(env, int(rng.integers(layout.n_shelves)), io=io)
                else:
                    core.set_io(env, int(rng.integers(len(layout.io_cells))), bool(rng.random() < 0.5))
                check_accounting(core)
            obs, mask = core.observe()
        check_observation(obs, mask, core)
        pos0, phase0, frozen0 = core.pos.copy(), core.phase.copy(), core.frozen.copy()
        np.testing.assert_array_equal(mask, expected_mask(core, pos0, frozen0))
        np.testing.assert_array_equal(obs[..., core.spec.slices["info_o"]], blocked_moves(layout, pos0))

        unmasked = rng.integers(0, N_MOVES, size=(n_envs, n))
        masked = (rng.random(mask.shape) * mask).argmax(axis=-1)
        a = np.where(rng.random((n_envs, n)) < world["p_unmasked"], unmasked, masked)
        res = core.step(a)

        kept = np.ones(n_envs, dtype=bool)
        kept[res.final_envs] = False
        check_step(core, a, pos0, phase0, frozen0, res, kept[:, None] & np.ones((1, n), dtype=bool))
        check_positions(core)
        check_accounting(core)
        obs2, mask2 = core.observe()
        np.testing.assert_array_equal(res.obs, obs2)
        np.testing.assert_array_equal(res.mask, mask2)
        for e in res.final_envs:  # auto-reset: a fresh episode
            assert core.t[e] == 0 and (core.returns[:, e] == 0).all()
            assert not core.failed[e].any()
        ended = res.terminated | res.truncated
        np.testing.assert_array_equal(np.flatnonzero(ended), res.final_envs)
        obs, mask = res.obs, res.mask


COMMON = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.slow
@COMMON
@given(worlds())
def test_step_invariants(world):
    run(world, events=False)


@pytest.mark.slow
@COMMON
@given(worlds())
def test_step_invariants_with_events(world):
    run(world, events=True)
