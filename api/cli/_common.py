"""What every command shares: exit codes, one-line errors, reading and writing files."""

from __future__ import annotations

import functools
import inspect
import types
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal, NoReturn, TypeVar, Union, get_args, get_origin

import annotated_types
import typer
from pydantic import BaseModel, ValidationError

from microbake.files import atomic_write

R = TypeVar("R")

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


def flag(name: str) -> str:
    """The option of a model field: ``max_level`` -> ``--max-level``."""
    return "--" + name.replace("_", "-")


def _option_type(annotation: Any) -> Any:
    """What the command line parses a field as (the model checks the rest): Literal -> its
    values' type, ``X | None`` -> the option type of X, or None."""
    origin = get_origin(annotation)
    if origin in (Union, types.UnionType):
        rest = [a for a in get_args(annotation) if a is not type(None)]
        return _option_type(rest[0]) | None
    if origin is Literal:
        return type(get_args(annotation)[0])
    return annotation


def model_options(model: type[BaseModel]) -> Callable[[Callable[..., R]], Callable[..., R]]:
    """One option per field of ``model`` on a typer command, spelled from the field: its
    name (``--max-level``; a bool ``--dedup/--no-dedup``), its description as the help, its
    default. The command is called with ``params``: the model of the given values; a value
    the model refuses is a one-line usage error (exit 2) naming the option."""

    def wrap(command: Callable[..., R]) -> Callable[..., R]:
        own = [p for p in inspect.signature(command, eval_str=True).parameters.values() if p.name != "params"]
        added = []
        for name, field in model.model_fields.items():
            kind = _option_type(field.annotation)
            decl = f"{flag(name)}/--no-{name.replace('_', '-')}" if kind is bool else flag(name)
            option = typer.Option(decl, help=field.description, show_default=field.default is not None)
            added.append(
                inspect.Parameter(
                    name, inspect.Parameter.KEYWORD_ONLY, default=field.default, annotation=Annotated[kind, option]
                )
            )

        @functools.wraps(command)
        def run(**kwargs: Any) -> R:
            given = {name: kwargs.pop(name) for name in model.model_fields}
            try:
                params = model.model_validate(given)
            except ValidationError as e:
                fail(_refusal(model, e), code=EXIT_UNREADABLE)
            return command(params=params, **kwargs)

        run.__signature__ = inspect.Signature([*own, *added])  # type: ignore[attr-defined]
        return run

    return wrap


def _refusal(model: type[BaseModel], e: ValidationError) -> str:
    """The first refused value as one line: ``--level must be 0..12, not 13``."""
    err = e.errors()[0]
    name = str(err["loc"][0]) if err["loc"] else ""
    field = model.model_fields.get(name)
    if field is None:
        return str(err["msg"])
    low = next((m.ge for m in field.metadata if isinstance(m, annotated_types.Ge)), None)
    high = next((m.le for m in field.metadata if isinstance(m, annotated_types.Le)), None)
    if low is not None and high is not None and isinstance(err.get("input"), int | float):
        return f"{flag(name)} must be {low}..{high}, not {err['input']}"
    return f"{flag(name)}: {err['msg'][0].lower()}{err['msg'][1:]}, not {err.get('input')!r}"
