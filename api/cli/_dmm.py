"""``microbake dmm compress`` and ``microbake dmm decompress``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from microbake import dmm
from microbake.api.cli._common import EXIT_INVALID, EXIT_UNREADABLE, fail, model_options, read_input, write_output
from microbake.api.models import DmmParams
from microbake.errors import InputError

dmm_app = typer.Typer(help="Compress and decompress displacement micromaps (DispC1).", no_args_is_help=True)


@dmm_app.command("compress")
@model_options(DmmParams)
def compress_cmd(
    input: Annotated[Path, typer.Argument(help="Uncompressed displacement .bary.", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="The DispC1 .bary to write.", show_default=False)],
    mesh: Annotated[
        Path | None,
        typer.Option("--mesh", help="OBJ, glTF or GLB with the triangles (vertex ids), if the .bary has none."),
    ] = None,
    threads: Annotated[int, typer.Option("--threads", help="Worker threads (output never depends on it).", min=1)] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print the stats as JSON.")] = False,
    *,
    params: DmmParams,
) -> None:
    """Compress to DispC1, watertight; the output passes `microbake bary validate --strict`.

    The options are those of a dmm-compress job's params (microbake.api.models.DmmParams)."""
    if params.psnr is not None and params.max_error is not None:
        fail("--psnr and --max-error exclude each other", code=2)
    data = read_input(input)
    topo = None
    if mesh is not None:
        try:
            topo = dmm.read_mesh_triangles(str(mesh))
        except OSError as e:
            fail(f"cannot read {mesh}: {e.strerror or e}", code=EXIT_UNREADABLE)
        except InputError as e:
            fail(f"{mesh}: not a usable mesh ({e})", code=EXIT_INVALID)
    try:
        out, stats = dmm.compress_bary(
            data,
            mesh=topo,
            min_psnr=50.0 if params.psnr is None else params.psnr,
            max_error=params.max_error,
            formats=params.formats,
            lossless_boundary=params.lossless_boundary,
            threads=threads,
            strategy=params.strategy,
            mips=params.mips,
        )
    except (dmm.DmmError, ValueError) as e:
        fail(f"{input}: {e}", code=EXIT_INVALID)
    write_output(output, out)
    _report(output, stats, as_json)


@dmm_app.command("decompress")
def decompress_cmd(
    input: Annotated[Path, typer.Argument(help="DispC1 .bary.", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="The R11 .bary to write.", show_default=False)],
    layout: Annotated[str, typer.Option("--layout", help="Value order: bird or umajor.")] = "bird",
    threads: Annotated[int, typer.Option("--threads", min=1)] = 1,
) -> None:
    """Decompress DispC1 values to R11_unorm_pack16."""
    if layout not in ("bird", "umajor"):
        fail(f"--layout must be bird or umajor, not {layout!r}", code=2)
    data = read_input(input)
    try:
        out = dmm.decompress_bary(data, layout="umajor" if layout == "umajor" else "bird", threads=threads)
    except (dmm.DmmError, ValueError) as e:
        fail(f"{input}: {e}", code=EXIT_INVALID)
    write_output(output, out)
    typer.echo(f"{output}: {len(out)} bytes, R11_unorm_pack16, {layout}")


def _report(output: Path, stats: dict[str, Any], as_json: bool) -> None:
    if as_json:
        sys.stdout.write(json.dumps({"output": str(output), **stats}, indent=2) + "\n")
        return
    psnr = "lossless" if stats["lossless"] else f"PSNR {stats['psnr']:.2f} dB"
    typer.echo(
        f"{output}: {stats['bytes']} bytes of DispC1 ({stats['bytes_per_micro_triangle']:.4f} B/µtri, "
        f"{stats['ratio_vs_16bit']:.1f}x vs 16-bit), {psnr}, max error {stats['max_error']}"
    )
    for h in stats["histogram"]:
        typer.echo(f"  level {h['subdiv_level']} {h['name']:<14} {h['count']:>8} triangles")
    if stats["edge_mismatches"] or stats["gate_failures"]:
        typer.echo(
            f"warning: {stats['edge_mismatches']} edge vertices not watertight, "
            f"{stats['gate_failures']} triangles below the quality target",
            err=True,
        )


__all__ = ["dmm_app"]
