"""Checkpoints: weights, optimiser, config, progress and every RNG state, written atomically.

``torch.load`` defaults to ``weights_only=True``, so everything stored is plain data: tensors,
numbers, strings, dicts and lists (numpy generators as ``bit_generator.state`` dicts).
"""

from __future__ import annotations

import io
from pathlib import Path

import torch

from ..atomic import write_atomic

FORMAT = "agvsim-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: missing, truncated, foreign or from another version."""


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write ``payload`` (plain data and tensors) with a format header, atomically."""
    data = {"format": FORMAT, "version": VERSION, **payload}
    buffer = io.BytesIO()
    torch.save(data, buffer)
    return write_atomic(path, lambda f: f.write(buffer.getvalue()))


def load_checkpoint(path: str | Path) -> dict:
    """Read a checkpoint written by :func:`save_checkpoint`, or raise :class:`CheckpointError`."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint not found")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for damaged files
        raise CheckpointError(f"{path}: not a readable checkpoint (truncated or damaged?): {err}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an agvsim checkpoint (no '{FORMAT}' header)")
    if data.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {data.get('version')} is not {VERSION}")
    return data
