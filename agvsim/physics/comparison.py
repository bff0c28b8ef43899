"""How closely the planar AGV model matches the wheeled one on the same episodes.

``agvsim validate --rungs async planar`` plays the same seeded episodes with the same actor in
asynchronous physics twice: with the wheeled reference model (rung ``async``) and with the
planar model (rung ``planar``). :class:`MoveLog` records, per episode, what the comparison
needs and the report does not otherwise keep: every move's kind and duration, and each AGV's
path as the sequence of cells it entered. :func:`compare_models` reduces both rungs to
figures a reader can judge the planar model by:

- **move durations** per kind (straight, quarter turn, half turn, wait): count, mean and the
  10th, 50th and 90th percentiles in each model, and the planar mean over the wheeled one;
- **paths**: the fraction of (episode, AGV) paths that are the identical cell sequence, and the
  mean Jaccard overlap of the cells each AGV visited (1 when every AGV visits the same cells);
- **clearances**: each model's mean episode minimum clearance and the largest per-episode gap.

A move's kind is its turn relative to the AGV's heading when it starts: the heading is the
direction of its last move that drove (east at reset, as the physics world starts AGVs). A
move that did not drive (a wait, or a move the move table refused) is a wait.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..episode import Hook
from ..moves import Move

MOVE_KINDS = ("straight", "quarter turn", "half turn", "wait")
"""Move kinds in report order."""
QUANTILES = (10, 50, 90)
"""Percentiles of the move durations reported per kind."""

_ANGLE = {Move.EAST: 0, Move.NORTH: 1, Move.WEST: 2, Move.SOUTH: 3}  # quarter turns from east


def move_kinds(records) -> list[tuple[str, float]]:
    """``(kind, seconds)`` of each :class:`~agvsim.physics.asynchronous.MoveRecord` (in order)."""
    heading: dict[int, int] = {}
    out = []
    for record in records:
        if not record.drove or record.move == Move.WAIT:
            out.append((MOVE_KINDS[3], float(record.seconds)))
            continue
        angle = _ANGLE[Move(record.move)]
        turn = (angle - heading.get(record.agv, 0)) % 4
        out.append((MOVE_KINDS[min(turn, 4 - turn)], float(record.seconds)))
        heading[record.agv] = angle
    return out


class MoveLog(Hook):
    """Per episode: the kind and duration of every move, and each AGV's path (cells entered)."""

    def __init__(self):
        self.episodes: dict[int, dict] = {}

    def on_reset(self, world, episodes) -> None:
        self._paths = [[int(c)] for c in np.asarray(world.pos)[0]]

    def on_step(self, world, actions, result, running) -> None:
        for path, cell in zip(self._paths, np.asarray(world.pos)[0].tolist(), strict=True):
            if cell != path[-1]:
                path.append(cell)

    def on_end(self, world, env, episode, metrics) -> None:
        self.episodes[episode] = {
            "moves": [[kind, round(s, 3)] for kind, s in move_kinds(getattr(world, "moves", []))],
            "paths": [list(p) for p in self._paths],
        }


def durations_by_kind(log: Sequence[dict]) -> dict[str, list[float]]:
    """Every move's seconds by kind (:data:`MOVE_KINDS`) over the episodes of a :class:`MoveLog`."""
    by_kind: dict[str, list[float]] = {kind: [] for kind in MOVE_KINDS}
    for episode in log:
        for kind, seconds in episode["moves"]:
            by_kind[kind].append(seconds)
    return by_kind


def _stats(values: list[float]) -> dict[str, float]:
    if not values:
        return {"count": 0, "mean": math.nan, **{f"p{q}": math.nan for q in QUANTILES}}
    quantiles = np.percentile(values, QUANTILES)
    return {"count": len(values), "mean": float(np.mean(values))} | {
        f"p{q}": float(v) for q, v in zip(QUANTILES, quantiles, strict=True)
    }


def compare_models(wheeled: dict, planar: dict) -> dict:
    """The comparison of two rung results (``episodes`` rows and ``moves`` logs, episode order)."""
    w_moves, p_moves = durations_by_kind(wheeled["moves"]), durations_by_kind(planar["moves"])
    durations = {}
    for kind in MOVE_KINDS:
        w, p = _stats(w_moves[kind]), _stats(p_moves[kind])
        ratio = p["mean"] / w["mean"] if w["count"] and p["count"] and w["mean"] > 0 else math.nan
        durations[kind] = {"wheeled": w, "planar": p, "mean_ratio": ratio}
    same, overlap = [], []
    for w_ep, p_ep in zip(wheeled["moves"], planar["moves"], strict=True):
        for w_path, p_path in zip(w_ep["paths"], p_ep["paths"], strict=True):
            same.append(w_path == p_path)
            a, b = set(w_path), set(p_path)
            overlap.append(len(a & b) / len(a | b))
    w_gap = [e["min_clearance"] for e in wheeled["episodes"]]
    p_gap = [e["min_clearance"] for e in planar["episodes"]]
    finite = [abs(a - b) for a, b in zip(w_gap, p_gap, strict=True) if math.isfinite(a) and math.isfinite(b)]
    return {
        "move_durations": durations,
        "paths": {
            "identical": float(np.mean(same)) if same else math.nan,
            "cell_overlap": float(np.mean(overlap)) if overlap else math.nan,
            "count": len(same),
        },
        "min_clearance": {
            "wheeled": float(np.mean(w_gap)) if w_gap else math.nan,
            "planar": float(np.mean(p_gap)) if p_gap else math.nan,
            "largest_episode_gap": max(finite) if finite else math.nan,
        },
    }


def comparison_markdown(comparison: dict, wheeled: str, planar: str) -> list[str]:
    """Report lines of :func:`compare_models`'s result (rungs ``wheeled`` and ``planar``)."""
    lines = [
        f"## Planar against wheeled ({planar} against {wheeled}, the same episodes)",
        "",
        "| move | moves (wheeled / planar) | mean s (wheeled / planar) | "
        + " | ".join(f"p{q} s" for q in QUANTILES)
        + " | planar / wheeled |",
        "|---|---|---|" + "---|" * len(QUANTILES) + "---|",
    ]

    def pair(kind: str, key: str) -> str:
        w, p = (comparison["move_durations"][kind][m][key] for m in ("wheeled", "planar"))
        return "— / —" if w != w and p != p else f"{w:.2f} / {p:.2f}"

    for kind in MOVE_KINDS:
        row = comparison["move_durations"][kind]
        ratio = row["mean_ratio"]
        lines.append(
            f"| {kind} | {row['wheeled']['count']} / {row['planar']['count']} | {pair(kind, 'mean')} | "
            + " | ".join(pair(kind, f"p{q}") for q in QUANTILES)
            + f" | {'—' if ratio != ratio else format(ratio, '.3f')} |"
        )
    paths, gap = comparison["paths"], comparison["min_clearance"]
    lines += [
        "",
        f"Paths: {100 * paths['identical']:.0f} % of the {paths['count']} AGV paths are the same cell "
        f"sequence; the cells visited overlap {100 * paths['cell_overlap']:.0f} % (mean Jaccard).",
        f"Minimum clearance: {gap['wheeled']:.3f} m wheeled, {gap['planar']:.3f} m planar (episode means; "
        f"the largest difference in one episode is {gap['largest_episode_gap']:.3f} m).",
        "",
    ]
    return lines
