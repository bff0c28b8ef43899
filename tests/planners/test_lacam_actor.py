"""The ``lacam`` actor: LaCAM online, a thin wrapper like ``cbs``, and finished AGVs that make way."""

from __future__ import annotations

import numpy as np

from agvsim.actors import make_actor
from agvsim.execution import LaCAMActor
from agvsim.grid import GridConfig, GridCore
from agvsim.layout import Layout


def test_lacam_is_an_actor_name():
    layout = Layout.preset("small")
    assert isinstance(make_actor("lacam", layout, GridConfig(n_agvs=3)), LaCAMActor)


def test_lacam_delivers_every_task_of_a_paper_fleet_with_finished_agvs_making_way():
    layout = Layout.preset("paper")
    done = {}
    for finished in ("park", "yield"):
        config = GridConfig(n_agvs=40, max_steps=300, finished=finished)
        core = GridCore(layout, config)
        obs, mask = core.reset(seed=7)
        actor = LaCAMActor()
        actor.reset(core.view, [np.random.default_rng(0)])
        while not core.ended[0]:
            res = core.step(actor.act(obs, mask, core.view))
            obs, mask = res.obs, res.mask
        done[finished] = int(core.queue.done[0])
    assert done["yield"] == 40 > done["park"]
