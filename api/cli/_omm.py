"""``microbake omm bake``: opacity micromaps from a glTF/GLB or an OBJ + texture."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from microbake import gltf, images, omm, omm_assets
from microbake.api.cli._common import EXIT_INVALID, EXIT_UNREADABLE, fail, model_options, write_output
from microbake.api.models import OmmParams
from microbake.errors import InputError

omm_app = typer.Typer(help="Bake opacity micromaps (OMM).", no_args_is_help=True)


@omm_app.command("bake")
@model_options(OmmParams)
def bake_cmd(
    mesh: Annotated[Path, typer.Argument(help="A .gltf, .glb or .obj.", show_default=False)],
    texture: Annotated[Path | None, typer.Option("--texture", help="Alpha texture (for an OBJ).")] = None,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="OUT.gltf, OUT.glb or OUT.bary.")] = None,
    raw_dir: Annotated[Path | None, typer.Option("--raw-dir", help="Write the API-ready arrays here.")] = None,
    stats_json: Annotated[Path | None, typer.Option("--stats-json", help="Write the stats as JSON here.")] = None,
    preview: Annotated[Path | None, typer.Option("--preview", help="PNG of the states over the UV square.")] = None,
    threads: Annotated[int, typer.Option("--threads", help="Worker threads (output never depends on it).", min=1)] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print the stats as JSON.")] = False,
    *,
    params: OmmParams,
) -> None:
    """Bake every MASK primitive (glTF) or the OBJ; write glTF with EXT_mesh_opacity_micromap or .bary.

    The bake options are those of an omm job's params (microbake.api.models.OmmParams)."""
    if params.level is not None and params.auto:
        fail("--level and --auto exclude each other", code=2)
    if output is not None and output.suffix.lower() not in (".gltf", ".glb", ".bary"):
        fail(f"-o must end in .gltf, .glb or .bary, not {output.name!r}", code=2)
    if output is not None and output.suffix.lower() != ".bary" and mesh.suffix.lower() == ".obj":
        fail("an OBJ input bakes to .bary (glTF output needs a glTF input)", code=2)
    if not mesh.is_file():
        fail(f"cannot read {mesh}: no such file", code=EXIT_UNREADABLE)
    if texture is not None and not texture.is_file():
        fail(f"cannot read texture {texture}: no such file", code=EXIT_UNREADABLE)

    progress = _progress_bar()
    try:
        asset = omm_assets.bake_asset(mesh, texture=texture, **params.model_dump(), threads=threads, progress=progress)
    except images.ImageError as e:
        fail(str(e), code=EXIT_UNREADABLE)
    except gltf.GltfError as e:
        fail(str(e), code=EXIT_INVALID)
    except InputError as e:  # OmmError and any other reader's
        fail(str(e), code=EXIT_INVALID)
    except OSError as e:
        fail(f"cannot read {mesh}: {e.strerror or e}", code=EXIT_UNREADABLE)
    for w in asset.warnings:
        typer.echo(f"warning: {w}", err=True)
    if not asset.primitives:
        fail(f"{mesh}: nothing to bake", code=EXIT_INVALID)
    try:
        if output is not None:
            if output.suffix.lower() == ".bary":
                write_output(output, asset.to_bary())
            else:
                asset.write(output)
        if raw_dir is not None:
            omm_assets.write_raw(asset, raw_dir)
        if preview is not None:
            images.save_png(preview, omm_assets.render_preview(asset))
    except omm.OmmError as e:  # a .bary when every triangle is uniform
        fail(f"{output}: {e}", code=EXIT_INVALID)
    except (OSError, images.ImageError, gltf.GltfError) as e:
        fail(f"cannot write the outputs: {e}", code=EXIT_UNREADABLE)
    stats = asset.stats()
    if stats_json is not None:
        write_output(stats_json, json.dumps(stats, indent=2).encode())
    if as_json:
        typer.echo(json.dumps(stats, indent=2))
        return
    for p in stats["primitives"]:
        typer.echo(
            f"{p['name']} [{p['material']}]: {p['triangles']} triangles, {p['omm_count']} OMMs, "
            f"{p['array_bytes']} bytes, known {100 * p['known_coverage']:.3f} %, "
            f"special indices {100 * p['special_index_share']:.1f} %"
        )
    if output is not None:
        typer.echo(f"wrote {output}")


def _progress_bar() -> Any:
    """A bar on stderr for interactive runs (nothing when stderr is not a terminal)."""
    if not sys.stderr.isatty():
        return None
    from rich.progress import Progress

    bar = Progress(transient=True)
    state: dict[str, Any] = {}

    def update(done: float, total: int, what: str) -> None:
        if "task" not in state:
            bar.start()
            state["task"] = bar.add_task("baking", total=max(total, 1))
        bar.update(state["task"], completed=done, description=f"baking {what}")
        if done >= total:
            bar.stop()

    return update
