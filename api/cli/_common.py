"""What every command shares: exit codes, one-line errors, reading and writing files."""

from __future__ import annotations

from pathlib import Path
from typing import NoReturn

import typer

from microbake.files import atomic_write

EXIT_OK, EXIT_INVALID, EXIT_UNREADABLE = 0, 1, 2


def fail(message: str, code: int = EXIT_INVALID) -> NoReturn:
    """A one-line error on stderr and the exit code."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def read_reason(path: Path) -> bytes | str:
    """The file's bytes, or a short reason it cannot be read."""
    try:
        return path.read_bytes()
    except IsADirectoryError:
        return "is a directory"
    except FileNotFoundError:
        return "no such file"
    except PermissionError:
        return "permission denied"
    except OSError as e:
        return e.strerror or str(e)


def read_input(path: Path) -> bytes:
    data = read_reason(path)
    if isinstance(data, str):
        fail(f"cannot read {path}: {data}", code=EXIT_UNREADABLE)
    return data


def write_output(path: Path, data: bytes) -> None:
    """Atomic: a temporary file beside the target, fsynced, then renamed over it; the mode a
    plain ``open()`` would give (``microbake.files.atomic_write``)."""
    if not path.parent.is_dir():
        fail(f"cannot write {path}: no such directory", code=EXIT_UNREADABLE)
    try:
        atomic_write(path, data)
    except OSError as e:
        fail(f"cannot write {path}: {e.strerror or e}", code=EXIT_UNREADABLE)
