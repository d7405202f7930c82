"""The ``microbake`` command line.

Exit codes, for every command: 0 success; 1 the input was read but is invalid (or a check
failed); 2 usage error or an unreadable input file.
"""

from __future__ import annotations

import typer

from microbake.api.cli._bary import bary_app
from microbake.api.cli._dmm import dmm_app
from microbake.api.cli._omm import omm_app
from microbake.api.cli._serve import serve_app

__all__ = ["app", "main"]

app = typer.Typer(
    name="microbake",
    help="Bake, compress and validate ray-tracing micromaps (.bary).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(bary_app, name="bary")
app.add_typer(dmm_app, name="dmm")
app.add_typer(omm_app, name="omm")
app.registered_commands += serve_app.registered_commands


def main() -> None:
    app()
