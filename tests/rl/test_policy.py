"""The policy floor: the network and observation spec from a config alone, a checkpoint read once
per process, and trained actors reaching ``agvsim.actors`` by registration, not by import."""

from __future__ import annotations

import subprocess
import sys

from agvsim.grid import GridConfig, GridCore
from agvsim.layout import resolve_layout
from agvsim.rl import policy
from agvsim.rl.config import TrainConfig


def test_the_observation_spec_is_the_worlds_without_building_one():
    for n in (1, 2, 5, 30):
        grid = GridConfig(n_agvs=n, max_neighbours=10)
        assert policy.observation_spec(grid) == GridCore(resolve_layout("paper"), grid).spec
    cfg = TrainConfig(grid=GridConfig(n_agvs=3))
    assert policy.build_policy(cfg).state_dict().keys() == policy.build_policy(cfg).state_dict().keys()


def test_a_checkpoint_is_read_once_per_process(tiny_checkpoint, monkeypatch):
    path = tiny_checkpoint()
    reads = []
    real = policy.load_checkpoint
    monkeypatch.setattr(policy, "load_checkpoint", lambda p: reads.append(p) or real(p))
    from agvsim.actors import resolve_actor

    first = policy.load_trained(path)
    for _ in range(3):
        resolve_actor(checkpoint=path)
    assert len(reads) <= 1 and policy.load_trained(path) is first


def test_the_actor_floor_does_not_import_the_learning_code():
    code = "import sys, agvsim.actors; assert not [m for m in sys.modules if m.startswith('agvsim.rl')]"
    subprocess.run([sys.executable, "-c", code], check=True)
