"""Conflicts between planned paths, as the search-based planners (CBS, PBS) need them.

These are the planners' own bookkeeping, fast and minimal; :mod:`agvsim.planners.check` checks
finished plans independently. Paths follow the package convention: an agent stays on its last
cell after its path ends.
"""

from __future__ import annotations


def at(path: list[int], t: int) -> int:
    """Cell of ``path`` at time ``t`` (its last cell once it has ended)."""
    return path[t] if t < len(path) else path[-1]


def first_conflict(paths: list[list[int]]) -> tuple | None:
    """The earliest conflict: ``("vertex", i, j, cell, t)`` or ``("swap", i, j, a, b, t)`` (i moves a -> b)."""
    horizon = max(len(p) for p in paths)
    n = len(paths)
    for t in range(horizon):
        seen: dict[int, int] = {}
        for i in range(n):
            c = at(paths[i], t)
            j = seen.get(c)
            if j is not None:
                return ("vertex", j, i, c, t)
            seen[c] = i
        if t + 1 < horizon:
            moves = {}
            for i in range(n):
                a, b = at(paths[i], t), at(paths[i], t + 1)
                if a != b:
                    j = moves.get((b, a))
                    if j is not None:
                        return ("swap", j, i, b, a, t)
                    moves[(a, b)] = i
    return None


def count_conflicts(paths: list[list[int]]) -> int:
    """Pairs of agents that conflict somewhere (a tie-breaker between nodes of equal cost)."""
    horizon = max(len(p) for p in paths)
    pairs = set()
    n = len(paths)
    for t in range(horizon):
        seen: dict[int, int] = {}
        moves: dict[tuple[int, int], int] = {}
        for i in range(n):
            c = at(paths[i], t)
            if c in seen:
                pairs.add((seen[c], i))
            seen[c] = i
            if t + 1 < horizon:
                nxt = at(paths[i], t + 1)
                if nxt != c:
                    if (nxt, c) in moves:
                        pairs.add((moves[(nxt, c)], i))
                    moves[(c, nxt)] = i
    return len(pairs)


def collide(p: list[int], q: list[int]) -> bool:
    """Whether two paths share a cell at a time or swap cells in one step."""
    for t in range(max(len(p), len(q))):
        a, b = at(p, t), at(q, t)
        if a == b:
            return True
        if at(p, t + 1) == b and at(q, t + 1) == a and a != b:
            return True
    return False
