"""``microbake bary validate`` and ``microbake bary info``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from microbake import bary
from microbake.api.cli._common import EXIT_INVALID, EXIT_OK, EXIT_UNREADABLE
from microbake.api.cli._common import read_reason as _read

bary_app = typer.Typer(help="Inspect and validate .bary files.", no_args_is_help=True)


def _where(p: bary.Problem) -> str:
    parts = [
        x
        for x in (
            p.property,
            f"group {p.group}" if p.group is not None else None,
            f"triangle {p.triangle}" if p.triangle is not None else None,
        )
        if x
    ]
    return f" [{', '.join(parts)}]" if parts else ""


@bary_app.command("validate")
def validate_cmd(
    files: Annotated[list[Path], typer.Argument(help="The .bary files to check.", show_default=False)],
    strict: Annotated[bool, typer.Option("--strict", help="Fail on Microbake's stricter checks too.")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON document.")] = False,
) -> None:
    """Check files against NVIDIA's loader/validator rules and Microbake's stricter checks.

    Exit 0 when all are valid, 1 when any is invalid, 2 when any cannot be read.
    """
    results: list[dict[str, Any]] = []
    unreadable = invalid = False
    for path in files:
        data = _read(path)
        if isinstance(data, str):
            unreadable = True
            results.append({"file": str(path), "valid": False, "error": f"cannot read {path}: {data}"})
            continue
        problems = bary.validate(data)
        failing = [p for p in problems if strict or p.severity == "error"]
        invalid = invalid or bool(failing)
        results.append({"file": str(path), "valid": not failing, "problems": [p.to_dict() for p in problems]})
    if as_json:
        doc = {"strict": strict, "valid": not (invalid or unreadable), "files": results}
        sys.stdout.write(json.dumps(doc, indent=2) + "\n")
    else:
        for r in results:
            if "error" in r:
                typer.echo(f"{r['file']}: error: {r['error']}", err=True)
                continue
            problems = [bary.Problem(**p) for p in r["problems"]]
            errors = sum(p.severity == "error" for p in problems)
            stricts = len(problems) - errors
            verdict = "valid" if r["valid"] else "INVALID"
            counts = f" ({errors} error(s), {stricts} strict)" if problems else ""
            typer.echo(f"{r['file']}: {verdict}{counts}")
            for p in problems:
                label = p.severity if (strict or p.severity == "error") else "warning"
                typer.echo(f"  {label}: {p.code}{_where(p)}: {p.message}")
    raise typer.Exit(EXIT_UNREADABLE if unreadable else EXIT_INVALID if invalid else EXIT_OK)


@bary_app.command("info")
def info_cmd(
    file: Annotated[Path, typer.Argument(help="The .bary file.", show_default=False)],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """Show properties, formats, groups, triangles, the level/format histogram and min/max."""
    data = _read(file)
    if isinstance(data, str):
        typer.echo(f"error: cannot read {file}: {data}", err=True)
        raise typer.Exit(EXIT_UNREADABLE)
    try:
        f = bary.from_bytes(data)
    except bary.BaryError as e:
        typer.echo(f"error: {file}: {e}", err=True)
        raise typer.Exit(EXIT_INVALID) from None
    s = bary.summary(f)
    if as_json:
        sys.stdout.write(json.dumps({"file": str(file), **s}, indent=2) + "\n")
        return
    typer.echo(f"{file}: {s['bytes']} bytes, {len(s['properties'])} properties")
    for p in s["properties"]:
        extra = f"  {p['format']} x {p['count']}" if "format" in p else ""
        typer.echo(f"  {p['name'] or 'unknown ' + p['id']:<34} {p['bytes']:>10} B{extra}")
    if "values" in s:
        v = s["values"]
        typer.echo(
            f"values: {v['format']}, {v['layout']}, {v['frequency']}, {v['count']} x {v['byte_size']} B "
            f"(aligned {v['byte_alignment']})"
        )
    typer.echo(f"groups: {len(s['groups'])}, triangles: {s['triangles']}")
    for h in s["histogram"]:
        typer.echo(f"  level {h['subdiv_level']:>2} {h['block_format_name']:<16} {h['count']:>8} triangles")
    if "min_max" in s:
        m = s["min_max"]
        typer.echo(f"min/max ({m['source']}): {m['min']} .. {m['max']}")
    for p in s["problems"]:
        typer.echo(f"  warning: {p['code']}: {p['message']}")
