"""Write files so that a crash never leaves a half-written one: temp file, fsync, rename."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO


def write_atomic(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> Path:
    """Call ``write(f)`` on a temp file beside ``path``, fsync it, then rename it over ``path``.

    A failure at any point leaves the previous ``path`` (if any) untouched and removes the temp
    file, so a run that crashes mid-save never corrupts an earlier checkpoint or output.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        # mkstemp makes the file 0600; keep the old file's mode, or the usual 0644.
        os.chmod(tmp, (path.stat().st_mode & 0o7777) if path.exists() else 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    sync_directory(path.parent)
    return path


def sync_directory(directory: Path) -> None:
    """Make the rename itself durable; not possible on every platform."""
    try:
        dir_fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    except OSError:
        pass
    finally:
        os.close(dir_fd)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    return write_atomic(path, lambda f: f.write(text.encode()))


def read_bytes(path: Path, what: str, error: type[Exception]) -> bytes:
    """The bytes of ``path``, or one line of ``error`` naming the file: missing, or unreadable."""
    if not path.is_file():
        raise error(f"{path}: {what} not found")
    try:
        return path.read_bytes()
    except OSError as err:
        raise error(f"{path}: cannot read {what}: {err.strerror or err}") from None


def read_text(path: Path, what: str, error: type[Exception]) -> str:
    """The UTF-8 text of ``path``, or one line of ``error`` naming the file (as :func:`read_bytes`)."""
    try:
        return read_bytes(path, what, error).decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"{path}: cannot read {what}: {err}") from None


class OutputError(ValueError):
    """An output path that cannot be written; one line naming the flag and the path."""


def check_writable(path: str | os.PathLike, flag: str, *, folder: bool = False) -> Path:
    """Refuse, before any work, an output that could not be written later: one :class:`OutputError`.

    ``path`` is a file to write (``folder=False``) or a folder to write files into. It may not
    exist yet: then its nearest existing ancestor must be a folder this process can create a
    file in (the folders between are made when the output is written). The folder is probed
    with an anonymous temp file, which leaves nothing behind, so a read-only file system or
    ``/proc`` fails even for root; a path under a regular file, and a file where a folder is
    wanted (or the other way round), fail before that.

    Returns ``path`` as a ``Path``.
    """
    path = Path(path)
    if path.exists():
        if folder and not path.is_dir():
            raise OutputError(f"{flag}: cannot write into {path}: it is a file, not a folder")
        if not folder and path.is_dir():
            raise OutputError(f"{flag}: cannot write {path}: it is a folder (give a file name)")
        _probe(path if folder else path.parent, path, flag)
        return path
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputError(f"{flag}: cannot write {path}: {ancestor} is a file, not a folder")
    _probe(ancestor, path, flag)
    return path


def _probe(folder: Path, path: Path, flag: str) -> None:
    """Create (and drop) an unnamed file in ``folder``, or one :class:`OutputError` for ``path``."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError:
        raise OutputError(f"{flag}: cannot write {path}: folder {folder} is not writable") from None
