"""Atomic file writes: every file sb3_meta writes is complete or absent, never half-written.

A write goes to a unique temporary file ``.<name>.<8 characters>.tmp`` in the target's folder, is flushed
and fsync'ed, and is renamed over the target (``os.replace`` is atomic on POSIX and Windows). Two processes
writing the same path each use their own temporary file, so the target always holds one whole version.

The temporary file is created with mode ``0o666`` less the process's umask at that moment, as ``open()``
creates files. A writer holds an exclusive ``flock`` on its temporary file (POSIX) until the rename; a
temporary file of the same target that no process holds is what a killed writer left, and the next write
of that target removes it.
"""

from __future__ import annotations

import contextlib
import io
import os
import pathlib
import re
import secrets
from collections.abc import Iterator
from typing import IO, Any

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows, where an open file cannot be removed
    fcntl = None  # type: ignore[assignment]

__all__ = ["atomic_open", "atomic_write_bytes", "atomic_write_text", "remove_stale_temporaries", "save_figure"]

PathLike = str | os.PathLike[str]


#: The characters of a temporary file's random part (those of ``tempfile.mkstemp``'s names).
_NAME_CHARACTERS = "abcdefghijklmnopqrstuvwxyz0123456789_"
#: ``os.open`` flags of a new temporary file: exclusive creation, no symbolic link followed, binary on Windows.
_CREATE_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)


def _temporary_pattern(target: pathlib.Path) -> re.Pattern[str]:
    """The names of the temporary files of ``target``: ``.<name>.<8 characters>.tmp``."""
    return re.compile(rf"\.{re.escape(target.name)}\.[{_NAME_CHARACTERS}]{{8}}\.tmp")


def _lock(descriptor: int, blocking: bool = True) -> bool:
    """Take an exclusive ``flock`` on ``descriptor``: ``False`` if another process holds it (non-blocking) or the file
    system refuses locks (then no writer's temporary there is taken for stale)."""
    if fcntl is None:  # pragma: no cover - Windows
        return True
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
    except OSError:
        return False
    return True


def _create_temporary(target: pathlib.Path) -> tuple[int, pathlib.Path]:
    """A new, locked temporary file next to ``target`` (mode 0o666 less the current umask), its descriptor and path."""
    while True:
        name = "".join(secrets.choice(_NAME_CHARACTERS) for _ in range(8))
        temporary = target.with_name(f".{target.name}.{name}.tmp")
        try:
            descriptor = os.open(temporary, _CREATE_FLAGS, 0o666)
        except FileExistsError:
            continue
        _lock(descriptor)  # where locks are refused, the save goes on (and no temporary there is removed)
        try:  # a writer removing stale temporaries may have taken this one before it was locked
            if os.path.samestat(os.fstat(descriptor), os.stat(temporary)):
                return descriptor, temporary
        except FileNotFoundError:
            pass
        os.close(descriptor)


def remove_stale_temporaries(path: PathLike) -> list[pathlib.Path]:
    """Remove the temporary files of ``path`` that killed writers left (those no live writer holds).

    :param path: the target file
    :return: the removed files
    """
    target = pathlib.Path(path)
    pattern = _temporary_pattern(target)
    try:
        candidates = [entry for entry in os.scandir(target.parent) if pattern.fullmatch(entry.name)]
    except FileNotFoundError:
        return []
    removed = []
    for entry in candidates:
        try:
            descriptor = os.open(entry.path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        except OSError:
            continue
        try:
            if _lock(descriptor, blocking=False) and os.path.samestat(os.fstat(descriptor), os.stat(entry.path)):
                os.unlink(entry.path)  # on Windows a file a writer has open cannot be removed: PermissionError
                removed.append(pathlib.Path(entry.path))
        except OSError:
            pass
        finally:
            os.close(descriptor)
    return removed


@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "wb", encoding: str | None = None) -> Iterator[IO[Any]]:
    """Open a temporary file that replaces ``path`` when the ``with`` block ends without an exception.

    On an exception the temporary file is removed and ``path`` keeps its previous content. Temporary files of
    ``path`` that killed writers left are removed first (:func:`remove_stale_temporaries`).

    :param path: the target file (its folder is created if needed)
    :param mode: ``"wb"`` or ``"w"`` (text)
    :param encoding: text encoding (text mode; default UTF-8)
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_open writes whole files: mode must be 'wb' or 'w', got {mode!r}.")
    target = pathlib.Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(target)
    descriptor, temporary = _create_temporary(target)
    try:
        with os.fdopen(descriptor, mode, encoding=(encoding or "utf-8") if mode == "w" else None) as file:
            yield file
            file.flush()
            os.fsync(file.fileno())
            if fcntl is not None:
                os.replace(temporary, target)  # while the lock is held: no other writer takes it for stale
        if fcntl is None:  # pragma: no cover - Windows renames closed files only
            os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise
    _fsync_folder(target.parent)


def _fsync_folder(folder: pathlib.Path) -> None:
    """Make the rename itself durable (a no-op where folders cannot be opened, e.g. Windows)."""
    with contextlib.suppress(OSError):
        descriptor = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)


def atomic_write_bytes(path: PathLike, data: bytes | bytearray | memoryview | io.BytesIO) -> None:
    """Write ``data`` to ``path`` atomically."""
    if isinstance(data, io.BytesIO):
        data = data.getbuffer()
    with atomic_open(path, "wb") as file:
        file.write(data)


def atomic_write_text(path: PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w", encoding=encoding) as file:
        file.write(text)


def save_figure(figure: Any, path: PathLike, **kwargs: Any) -> str:
    """``figure.savefig`` through :func:`atomic_open` (the format follows the suffix, PNG without one)."""
    suffix = pathlib.Path(path).suffix.lstrip(".").lower() or "png"
    with atomic_open(path) as file:
        figure.savefig(file, format=suffix, **kwargs)
    return str(path)
