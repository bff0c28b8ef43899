"""Checkpoints: weights, optimiser, config, layout, progress and every RNG state, written atomically.

``torch.load`` runs with ``weights_only=True``, so everything stored is plain data: tensors,
numbers, strings, dicts and lists (numpy generators as ``bit_generator.state`` dicts).

A checkpoint carries its warehouse: the layout's full data (:meth:`Layout.to_dict`) and the
sha256 of its canonical JSON. A config names its layout by a path or preset that can move,
vanish or be edited, so evaluating, rendering or resuming always uses the embedded copy, from
any working directory, and the hash catches a damaged or hand-edited one.

Loading checks the whole payload in one place (:func:`load_checkpoint`) and turns whatever is
wrong (an empty, truncated, random or foreign file, a missing or mistyped field, weights for
another network) into one line of :class:`CheckpointError` naming the file and the mismatch,
never a multi-line torch message.
"""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import torch

from ..atomic import read_bytes, write_atomic
from ..layout import Layout, layout_from_record
from .config import TrainConfig, from_dict

FORMAT = "agvsim-checkpoint"
#: 2: the layout is embedded (``layout``: its data and sha256); 1 only named it by path.
VERSION = 2

_ZIP_MAGIC = b"PK\x03\x04"  # torch.save writes a zip archive

_INT = (int,)
_NUMBER = (int, float)
#: Every field a checkpoint must hold, with the types it must have.
FIELDS: dict[str, tuple[type, ...]] = {
    "config": (dict,),
    "layout": (dict,),
    "model": (dict,),
    "optimizer": (dict,),
    "iteration": _INT,
    "env_steps": _INT,
    "rows": (list,),
    "convergence": (dict,),
    "hold": _INT,
    "wall": _NUMBER,
    "rng": (dict,),
    "world_rng": (dict,),
}
_CONVERGENCE_KEYS = {"episode", "env_steps", "rolling_mean"}


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: missing, truncated, foreign, from another version or run."""


# ---------------------------------------------------------------------- save and load
def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """Write ``payload`` (plain data and tensors) with a format header, atomically."""
    data = {"format": FORMAT, "version": VERSION, **payload}
    buffer = io.BytesIO()
    torch.save(data, buffer)
    return write_atomic(path, lambda f: f.write(buffer.getvalue()))


def load_checkpoint(path: str | Path) -> dict:
    """Read and check a checkpoint written by :func:`save_checkpoint`.

    Returns the payload with ``config`` as a :class:`TrainConfig` and ``layout`` as the embedded
    :class:`Layout` (hash-checked); raises a one-line :class:`CheckpointError` otherwise.
    """
    path = Path(path)
    data = _read(path)
    _check_header(data, path)
    _check_fields(data, path)
    return {**data, "config": _config(data["config"], path), "layout": _layout(data["layout"], path)}


def _read(path: Path):
    raw = read_bytes(path, "checkpoint", CheckpointError)
    if not raw:
        raise CheckpointError(f"{path}: empty file (0 bytes)")
    try:
        return torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types, with multi-line advice; say it in one line
        if not raw.startswith(_ZIP_MAGIC):
            raise CheckpointError(f"{path}: not a torch checkpoint (random or damaged bytes)") from None
        if isinstance(err, pickle.UnpicklingError):
            raise CheckpointError(
                f"{path}: damaged or foreign checkpoint (holds objects other than tensors and plain data)"
            ) from None
        raise CheckpointError(f"{path}: truncated or damaged checkpoint ({one_line(err)})") from None


def _check_header(data, path: Path) -> None:
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not an agvsim checkpoint (no '{FORMAT}' header)")
    version = data.get("version")
    if version == 1:
        raise CheckpointError(
            f"{path}: checkpoint version 1 is from an older agvsim that did not store the layout; "
            f"this one reads version {VERSION} (train the run again)"
        )
    if version != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {version!r} is not {VERSION}")


def _check_fields(data: dict, path: Path) -> None:
    """Every field present with its type, and the nested structure the loaders index into."""
    for key, types in FIELDS.items():
        if key not in data:
            raise CheckpointError(f"{path}: checkpoint has no '{key}' (incomplete or foreign)")
        value = data[key]
        if not isinstance(value, types) or isinstance(value, bool):
            expected = " or ".join(t.__name__ for t in types)
            raise CheckpointError(
                f"{path}: checkpoint field '{key}' is {type(value).__name__}, expected {expected}"
            )
    for name, tensor in data["model"].items():
        if not isinstance(name, str) or not isinstance(tensor, torch.Tensor):
            raise CheckpointError(
                f"{path}: checkpoint field 'model' holds {type(tensor).__name__} at {name!r}, expected tensors"
            )
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            # A network with a NaN or infinite weight acts as if every move were masked: refuse it.
            raise CheckpointError(
                f"{path}: checkpoint weight {name!r} holds NaN or infinite values (a diverged run)"
            )
    nested = {
        "optimizer": {"state": dict, "param_groups": list},
        "layout": {"data": dict, "sha256": str},
        "rng": {"bit_generator": str, "state": dict},
        "world_rng": {"bit_generator": str, "state": dict},
    }
    for key, fields in nested.items():
        for sub, kind in fields.items():
            if not isinstance(data[key].get(sub), kind):
                raise CheckpointError(
                    f"{path}: checkpoint field '{key}.{sub}' is missing or not a {kind.__name__}"
                )
    if set(data["convergence"]) != _CONVERGENCE_KEYS:
        raise CheckpointError(
            f"{path}: checkpoint field 'convergence' has keys {sorted(data['convergence'])}, "
            f"expected {sorted(_CONVERGENCE_KEYS)}"
        )
    if not all(isinstance(row, dict) for row in data["rows"]):
        raise CheckpointError(f"{path}: checkpoint field 'rows' must be a list of tables")


def _config(data: dict, path: Path) -> TrainConfig:
    try:
        cfg = from_dict(TrainConfig, data, f"{path} config")
        cfg.validate()
    except (ValueError, TypeError) as err:
        raise CheckpointError(_prefixed(err, f"{path} config")) from None
    return cfg


def _layout(record: dict, path: Path) -> Layout:
    try:
        return layout_from_record(record, source=f"{path} layout")
    except (ValueError, TypeError) as err:
        raise CheckpointError(_prefixed(err, f"{path} layout")) from None


# ---------------------------------------------------------------------- restoring state
def check_fits(saved: TrainConfig, run: TrainConfig, path: str | Path) -> None:
    """The checkpoint's network must be the run's: the same method and observation and, for the
    paper's observation (whose network has a fleet-size dimension), the same fleet size; a network
    on the ``local`` observation runs any fleet (its window must match: :func:`load_weights`)."""
    if (saved.method, saved.grid.obs) != (run.method, run.grid.obs) or (
        run.grid.obs == "paper" and saved.grid.n_agvs != run.grid.n_agvs
    ):
        raise CheckpointError(
            f"{path}: checkpoint is for method '{saved.method}' with {saved.grid.n_agvs} AGVs "
            f"(observation '{saved.grid.obs}'), but the run uses '{run.method}' with "
            f"{run.grid.n_agvs} (observation '{run.grid.obs}')"
        )


def load_weights(net: torch.nn.Module, state: dict, path: str | Path) -> None:
    """``net.load_state_dict(state)``, with one line naming the first missing, extra or misshapen weight."""
    expected = net.state_dict()
    missing = [k for k in expected if k not in state]
    extra = [k for k in state if k not in expected]
    shapes = [k for k in expected if k in state and state[k].shape != expected[k].shape]
    problems = []
    if missing:
        problems.append(f"{len(missing)} missing (e.g. '{missing[0]}')")
    if extra:
        problems.append(f"{len(extra)} unexpected (e.g. '{extra[0]}')")
    if shapes:
        k = shapes[0]
        problems.append(
            f"{len(shapes)} of another shape (e.g. '{k}' is {tuple(state[k].shape)}, "
            f"expected {tuple(expected[k].shape)})"
        )
    if problems:
        raise CheckpointError(f"{path}: checkpoint weights do not fit the network: {'; '.join(problems)}")
    restore(net.load_state_dict, state, path, "model")


def restore(load, state, path: str | Path, field: str) -> None:
    """Call ``load(state)`` (a ``load_state_dict`` or a setter); any failure becomes one line."""
    try:
        load(state)
    except (RuntimeError, ValueError, TypeError, KeyError, IndexError) as err:
        raise CheckpointError(
            f"{path}: checkpoint field '{field}' cannot be restored: {one_line(err)}"
        ) from None


def one_line(err: BaseException | str, limit: int = 160) -> str:
    """The first line of an error message, shortened: torch's advice runs to many lines."""
    text = str(err).strip() or type(err).__name__
    line = text.splitlines()[0].strip()
    if len(line) > limit and ". " in line[:limit]:
        line = line[: line.index(". ")]  # the first sentence says what went wrong; the rest advises
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _prefixed(err: BaseException, source: str) -> str:
    """One line that starts with ``source`` (config and layout errors usually already do)."""
    line = one_line(err, limit=300)
    return line if line.startswith(source) else f"{source}: {line}"
