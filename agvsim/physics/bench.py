"""Real-time factor of the physics warehouse, bare and under the grid-action controller.

``agvsim bench physics`` prints a table for 1, 5, 10 and 50 AGVs (``--n-agvs``) on the paper
warehouse (``--layout``), for the wheeled AGV model or, side by side, each of ``--agv-model``
(:func:`~agvsim.physics.config.model_config`: the planar model on its own step). The AGVs start on every other cell of the horizontal aisles and shuttle east and west
in lockstep, so every macro-step moves every AGV (a 180 degree turn and one cell, about 4.6 s
of simulated time) and no two AGVs ever meet. The controller figure is
:meth:`PhysicsDriver.macro_step` (control law, divergence checks, contact sampling and metrics
included); the bare figure replays the same wheel commands with plain ``mj_step``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from ..layout import Cell, Layout
from ..moves import Move
from .config import PhysicsConfig
from .driver import PhysicsDriver


@dataclass(frozen=True)
class BenchResult:
    """One row of the benchmark."""

    n_agvs: int
    """AGVs in the warehouse."""
    agv_model: str
    """``PhysicsConfig.agv_model`` measured."""
    sim_seconds: float
    """Simulated seconds per measurement."""
    bare_rtf: float
    """Simulated seconds per wall second with bare ``mj_step``."""
    controller_rtf: float
    """Simulated seconds per wall second under the controller (macro-steps)."""
    macro_steps_per_s: float
    """Macro-steps (every AGV executes one move) per wall second."""
    overhead: float
    """Extra wall time of the controller layer over bare stepping, as a fraction."""


def shuttle_cells(layout: Layout, n_agvs: int) -> np.ndarray:
    """Start cells on every other cell of rows whose east neighbour is also free aisle."""
    kind = layout.kind
    cells = [
        layout.cell(r, c)
        for r in range(layout.height)
        for c in range(1, layout.width - 1, 2)
        if kind[r, c] == Cell.FREE and kind[r, c + 1] == Cell.FREE
    ]
    if n_agvs > len(cells):
        raise ValueError(f"{layout!r} has room for {len(cells)} shuttling AGVs, asked for {n_agvs}")
    return np.array(cells[:n_agvs], dtype=np.int64)


def benchmark_realtime(
    n_agvs: int,
    seconds: float = 10.0,
    layout: Layout | None = None,
    cfg: PhysicsConfig | None = None,
    repeats: int = 3,
) -> BenchResult:
    """Measure controller and bare real-time factors over about ``seconds`` of simulated time.

    The bare figure replays the wheel commands the controller produced (recorded in an untimed
    first pass; the simulation is deterministic) with one ``mj_step(nstep=decimation)`` call per
    control tick, so both figures simulate the same motion and contacts. The two are timed
    alternately ``repeats`` times and the fastest of each is kept (as ``timeit`` does), which
    filters out other processes competing for the CPU.
    """
    layout = layout or Layout.preset("paper")
    cfg = cfg or PhysicsConfig()
    driver = PhysicsDriver(layout, n_agvs, cfg, start_cells=shuttle_cells(layout, n_agvs))
    m, d = driver.model, driver.data
    moves = [np.full(n_agvs, Move.EAST), np.full(n_agvs, Move.WEST)]

    def run(n_macro: int | None) -> tuple[float, float, int]:
        driver.reset()
        sim, wall, count = 0.0, 0.0, 0
        while (sim < seconds) if n_macro is None else (count < n_macro):
            t = time.perf_counter()
            report = driver.macro_step(moves[count % 2])
            wall += time.perf_counter() - t
            sim, count = sim + report.time_s, count + 1
            if report.timed_out:
                raise RuntimeError(f"benchmark macro-step {count} timed out: {report}")
        return sim, wall, count

    def replay(commands: list[np.ndarray]) -> float:
        driver.reset()
        t = time.perf_counter()
        for ctrl in commands:
            d.ctrl[:] = ctrl
            mujoco.mj_step(m, d, cfg.control_decimation)
        return time.perf_counter() - t

    # The actuator commands as written (wheel speeds, or the planar model's servo velocities).
    commands: list[np.ndarray] = []
    write = driver._write_ctrl
    driver._write_ctrl = lambda wheels: (write(wheels), commands.append(d.ctrl.copy()))
    _, _, n_macro = run(None)
    driver._write_ctrl = write
    wall, bare_wall = np.inf, np.inf
    for _ in range(max(1, repeats)):
        sim, w, count = run(n_macro)
        wall = min(wall, w)
        bare_wall = min(bare_wall, replay(commands))
    bare_sim = len(commands) * cfg.control_dt
    return BenchResult(
        n_agvs=n_agvs,
        agv_model=cfg.agv_model,
        sim_seconds=sim,
        bare_rtf=bare_sim / bare_wall,
        controller_rtf=sim / wall,
        macro_steps_per_s=count / wall,
        overhead=(wall / sim) / (bare_wall / bare_sim) - 1.0,
    )
