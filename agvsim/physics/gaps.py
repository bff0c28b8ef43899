"""The gap between two AGV chassis boxes, box to box, as the footprints really are.

The centre-distance clearance (``min_clearance``: centre distance less two footprint radii)
treats each chassis as the circle round it, so two AGVs side by side or nose to tail read closer
than they are, and a reading above zero cannot rule a touch out either way. :func:`box_gaps` is
the distance between the two oriented rectangles: for disjoint convex polygons the closest points
include a corner of one of them, so it is the least distance of a corner of either box to the
other box; overlapping boxes (which the separating-axis test finds) get minus their penetration
depth along the axis that separates them least.
"""

from __future__ import annotations

import numpy as np

__all__ = ["box_gaps"]

_CORNERS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])


def box_gaps(xy_a: np.ndarray, yaw_a: np.ndarray, xy_b: np.ndarray, yaw_b: np.ndarray, half) -> np.ndarray:
    """``[k]`` gaps in metres between boxes ``a`` and ``b`` (``xy [k, 2]``, ``yaw [k]``), both with
    half extents ``half = (along, across)``; negative where they overlap."""
    half = np.asarray(half, dtype=np.float64)
    axes_a, axes_b = _axes(yaw_a), _axes(yaw_b)  # [k, 2 axes, 2]
    d = xy_b - xy_a  # [k, 2]
    # Separating-axis test on the four face normals: separation along each (negative: overlap).
    axes = np.concatenate([axes_a, axes_b], axis=1)  # [k, 4, 2]
    reach_a = np.abs(np.einsum("kij,kaj->kia", axes, axes_a)) @ half  # [k, 4]
    reach_b = np.abs(np.einsum("kij,kaj->kia", axes, axes_b)) @ half
    separation = np.abs(np.einsum("kij,kj->ki", axes, d)) - reach_a - reach_b
    apart = separation.max(axis=1)
    corner = np.minimum(_corner_distance(d, axes_a, axes_b, half), _corner_distance(-d, axes_b, axes_a, half))
    return np.where(apart > 0, corner, apart)


def _axes(yaw: np.ndarray) -> np.ndarray:
    """``[k, 2, 2]`` the unit vectors along and across each box."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)], axis=1)


def _corner_distance(
    d: np.ndarray, axes_from: np.ndarray, axes_to: np.ndarray, half: np.ndarray
) -> np.ndarray:
    """``[k]`` least distance from a corner of the box with ``axes_from`` at the origin to the box
    with ``axes_to`` centred at ``d``."""
    corners = (_CORNERS * half) @ axes_from  # [k, 4, 2] corner offsets in the world
    local = np.einsum("kcj,kaj->kca", corners - d[:, None, :], axes_to)  # in the other box's frame
    outside = np.maximum(np.abs(local) - half, 0.0)
    return np.sqrt((outside * outside).sum(axis=2)).min(axis=1)
