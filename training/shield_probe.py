"""What limits a shielded fleet: the shield, or the preferences it orders (docs/fleet.md, "Training behind the shield").

The PIBT collision shield (``agvsim.execution.shield``) turns each AGV's ranking of its moves into
conflict-free moves. This probe feeds it three kinds of ranking on one lifelong case and prints
tasks done beside PIBT's:

- ``cost-to-go``: an oracle that ranks the allowed moves by the path distance they leave to the
  AGV's target (nearest first, waiting before detours): the ranking PIBT itself would use;
- each checkpoint given, greedy;

each at several shield patiences (steps an AGV waits before it pushes towards its target; 0 is
PIBT's own rule). Seed 1 (probe seeds; the held-out figures use 777)::

    .venv/bin/python training/shield_probe.py --layout warehouse-10x10 --n-agvs 50 \
        --checkpoints assets/checkpoints/fleet-local-lstm.pt --patience 0 1 2
"""

from __future__ import annotations

import argparse

import numpy as np

from agvsim.actors import make_actor
from agvsim.episode import run_episodes
from agvsim.execution.shield import CollisionShield
from agvsim.grid import GridConfig
from agvsim.layout import resolve_layout
from agvsim.rl.actor import CheckpointActor
from agvsim.worlds import make_world


class CostToGo:
    """Move probabilities from the path distance each allowed move leaves (an oracle preference)."""

    name, greedy = "cost-to-go", True

    def reset(self, view, rngs) -> None:
        pass

    def probabilities(self, obs, mask, view) -> np.ndarray:
        layout = view.layout
        nxt = layout.next_cell[view.pos]  # [E, N, 5]
        dist = layout.fields.lookup(layout.target_slot[view.target][..., None], nxt).astype(np.float64)
        weight = np.exp(-3.0 * (dist - dist.min(axis=-1, keepdims=True))) * (mask > 0)
        return weight / weight.sum(axis=-1, keepdims=True)


def tasks(actor, layout, config, episodes: int, seed: int) -> list[float]:
    world = make_world("grid", layout, config, episodes=episodes)
    return [m["tasks_done"] for m in run_episodes(world, actor, episodes, seed=seed).metrics]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layout", default="warehouse-10x10")
    parser.add_argument("--n-agvs", type=int, default=50)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--checkpoints", nargs="*", default=[])
    parser.add_argument("--patience", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    layout = resolve_layout(args.layout)
    config = GridConfig(n_agvs=args.n_agvs, lifelong=True, max_steps=args.steps, obs="local")
    pibt = np.mean(tasks(make_actor("pibt", layout, config), layout, config, args.episodes, args.seed))
    print(
        f"| preferences | patience | tasks done ({args.layout}, {args.n_agvs} AGVs, {args.steps} steps) | of PIBT |"
    )
    print("|---|---|---|---|")
    print(f"| PIBT itself | | {pibt:.1f} | 100 % |")
    for label, make in [("cost-to-go", CostToGo)] + [
        (c, lambda c=c: CheckpointActor.load(c)) for c in args.checkpoints
    ]:
        for patience in args.patience:
            done = np.mean(
                tasks(CollisionShield(make(), patience=patience), layout, config, args.episodes, args.seed)
            )
            print(f"| {label} | {patience} | {done:.1f} | {100 * done / pibt:.0f} % |", flush=True)


if __name__ == "__main__":
    main()
