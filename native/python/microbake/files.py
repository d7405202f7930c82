"""Atomic file writes: a temporary file beside the target, fsynced, renamed into place, and
the folder fsynced, so a reader (or a crash) sees the whole old file or the whole new one.

:func:`atomic_write` writes bytes held in memory; :class:`AtomicFile` is the same for a file
written piece by piece whose final name may be known only at the end (an upload named by
its hash); :func:`move_into_place` renames an already complete file. Every writer of the
project (glTF/GLB and ``.bary`` outputs, the CLI, the blob store, the broker's message
files) goes through here.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path
from typing import IO

__all__ = ["AtomicFile", "atomic_write", "fsync_dir", "move_into_place"]

_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)


class AtomicFile:
    """A new temporary file in ``folder`` (its name starts with ``.``, so a folder scan can
    skip it): :meth:`write` pieces, :meth:`close` flushes and fsyncs, :meth:`commit` renames
    it to its final name; :meth:`abort` removes it (also after :meth:`close`).

    The file gets the mode a plain ``open(path, "wb")`` gives a new file (0o666 less the
    umask, default ACLs applied): it is created exclusively with mode 0o666, which the
    kernel masks just as for ``open()``, and the rename keeps it. (``mkstemp`` creates
    0o600; reading the umask would need ``os.umask`` twice, which is not thread-safe.)
    """

    def __init__(self, folder: str | os.PathLike[str], name: str = "file") -> None:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for _ in range(100):
            path = folder / f".{name}.{secrets.token_hex(6)}.tmp"
            try:
                fd = os.open(path, _FLAGS, 0o666)
                break
            except FileExistsError:
                continue
        else:
            raise FileExistsError(f"cannot create a temporary file in {folder}")
        self.path = path
        self._file: IO[bytes] | None = os.fdopen(fd, "wb")

    def write(self, data: bytes | bytearray | memoryview) -> None:
        if self._file is None:
            raise ValueError(f"{self.path} is closed")
        self._file.write(data)

    def close(self) -> Path:
        """Flushes and fsyncs the temporary file; returns its path."""
        if self._file is not None:
            f, self._file = self._file, None
            try:
                f.flush()
                os.fsync(f.fileno())
            finally:
                f.close()
        return self.path

    def commit(self, path: str | os.PathLike[str]) -> None:
        """Closes the file (if not yet) and renames it over ``path`` (same file system)."""
        try:
            self.close()
            move_into_place(self.path, path)
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        if self._file is not None:
            f, self._file = self._file, None
            with contextlib.suppress(OSError):  # a full disk fails the flush of what is buffered
                f.close()
        with contextlib.suppress(OSError):
            os.unlink(self.path)


def atomic_write(
    path: str | os.PathLike[str],
    data: bytes | bytearray | memoryview,
    *,
    tmp_dir: str | os.PathLike[str] | None = None,
) -> None:
    """Writes ``data`` to ``path`` atomically (its folder is made when missing). The
    temporary file goes beside ``path``, or into ``tmp_dir`` (on the same file system)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    f = AtomicFile(path.parent if tmp_dir is None else tmp_dir, path.name)
    try:
        f.write(data)
    except BaseException:
        f.abort()
        raise
    f.commit(path)


def move_into_place(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
    """Renames a complete (fsynced) file over ``dst`` and fsyncs ``dst``'s folder, so the new
    name survives a crash."""
    os.replace(src, dst)
    fsync_dir(Path(dst).parent)


def fsync_dir(path: str | os.PathLike[str]) -> None:
    """Makes a folder's entries durable (best effort: some file systems cannot open a folder)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
