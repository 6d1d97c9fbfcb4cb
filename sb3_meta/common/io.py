"""Atomic file writes: every file sb3_meta writes is complete or absent, never half-written.

A write goes to a unique temporary file in the target's folder, is flushed and fsync'ed, and is
renamed over the target (``os.replace`` is atomic on POSIX and Windows). Two processes writing
the same path each use their own temporary file, so the target always holds one whole version.
"""

from __future__ import annotations

import contextlib
import io
import os
import pathlib
import tempfile
from collections.abc import Iterator
from typing import IO, Any

__all__ = ["atomic_open", "atomic_write_bytes", "atomic_write_text", "save_figure"]

PathLike = str | os.PathLike[str]


def _new_file_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


_NEW_FILE_MODE = _new_file_mode()


@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "wb", encoding: str | None = None) -> Iterator[IO[Any]]:
    """Open a temporary file that replaces ``path`` when the ``with`` block ends without an exception.

    On an exception the temporary file is removed and ``path`` keeps its previous content.

    :param path: the target file (its folder is created if needed)
    :param mode: ``"wb"`` or ``"w"`` (text)
    :param encoding: text encoding (text mode; default UTF-8)
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_open writes whole files: mode must be 'wb' or 'w', got {mode!r}.")
    target = pathlib.Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, mode, encoding=(encoding or "utf-8") if mode == "w" else None) as file:
            yield file
            file.flush()
            os.fsync(file.fileno())
        os.chmod(temporary, _NEW_FILE_MODE)  # mkstemp's 0600 -> what open() would give (0644 under umask 022)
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
