"""``microbake omm bake``: opacity micromaps from a glTF/GLB or an OBJ + texture."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any, Literal, cast

import typer

from microbake import gltf, images, omm, omm_assets
from microbake.api.cli._common import EXIT_INVALID, EXIT_UNREADABLE, fail, write_output
from microbake.errors import InputError

omm_app = typer.Typer(help="Bake opacity micromaps (OMM).", no_args_is_help=True)

_ADDRESS_HELP = "Address mode, one or u,v: " + ", ".join(omm.ADDRESS_MODES) + " [default: the sampler's]."


@omm_app.command("bake")
def bake_cmd(
    mesh: Annotated[Path, typer.Argument(help="A .gltf, .glb or .obj.", show_default=False)],
    texture: Annotated[Path | None, typer.Option("--texture", help="Alpha texture (for an OBJ).")] = None,
    level: Annotated[int | None, typer.Option("--level", help="Subdivision level 0..12 [default: 4].")] = None,
    auto: Annotated[bool, typer.Option("--auto", help="Levels from texel density instead of --level.")] = False,
    texels: Annotated[float, typer.Option("--texels-per-microtri", help="--auto: texels per micro-triangle.")] = 2.0,
    max_level: Annotated[int, typer.Option("--max-level", help="--auto: the highest level.")] = 8,
    fmt: Annotated[int, typer.Option("--format", help="2 (2-state) or 4 (4-state).")] = 4,
    cutoff: Annotated[float | None, typer.Option("--cutoff", help="Alpha cutoff [default: the material's].")] = None,
    compare: Annotated[
        str | None, typer.Option("--compare", help="Opaque when alpha > (gt) or >= (ge) the cutoff [glTF: ge].")
    ] = None,
    filt: Annotated[str | None, typer.Option("--filter", help="linear or nearest [default: the sampler's].")] = None,
    address: Annotated[str | None, typer.Option("--address", help=_ADDRESS_HELP)] = None,
    promotion: Annotated[
        str, typer.Option("--promotion", help="Unknowns: force-opaque, force-transparent or nearest.")
    ] = "force-opaque",
    include_blend: Annotated[bool, typer.Option("--include-blend", help="Bake BLEND materials too (cutoff 0.5).")] = (
        False
    ),
    mips: Annotated[int, typer.Option("--mips", help="A known state holds in mips 0..N-1.", min=1)] = 1,
    budget: Annotated[
        int | None, typer.Option("--max-array-bytes", help="Lower levels until the array data fits.", min=0)
    ] = None,
    no_special: Annotated[
        bool, typer.Option("--no-special-indices", help="Uniform triangles get a block, not a special index.")
    ] = False,
    no_dedup: Annotated[bool, typer.Option("--no-dedup", help="Bake and store every triangle on its own.")] = False,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="OUT.gltf, OUT.glb or OUT.bary.")] = None,
    raw_dir: Annotated[Path | None, typer.Option("--raw-dir", help="Write the API-ready arrays here.")] = None,
    stats_json: Annotated[Path | None, typer.Option("--stats-json", help="Write the stats as JSON here.")] = None,
    preview: Annotated[Path | None, typer.Option("--preview", help="PNG of the states over the UV square.")] = None,
    threads: Annotated[int, typer.Option("--threads", help="Worker threads (output never depends on it).", min=1)] = 1,
    as_json: Annotated[bool, typer.Option("--json", help="Print the stats as JSON.")] = False,
) -> None:
    """Bake every MASK primitive (glTF) or the OBJ; write glTF with EXT_mesh_opacity_micromap or .bary."""
    if level is not None and auto:
        fail("--level and --auto exclude each other", code=2)
    if level is not None and not 0 <= level <= omm.MAX_LEVEL:
        fail(f"--level must be 0..{omm.MAX_LEVEL}, not {level}", code=2)
    if not 0 <= max_level <= omm.MAX_LEVEL:
        fail(f"--max-level must be 0..{omm.MAX_LEVEL}, not {max_level}", code=2)
    if fmt not in (2, 4):
        fail(f"--format is 2 or 4, not {fmt}", code=2)
    if compare not in (None, "gt", "ge"):
        fail(f"--compare is gt or ge, not {compare!r}", code=2)
    if filt not in (None, "linear", "nearest"):
        fail(f"--filter is linear or nearest, not {filt!r}", code=2)
    if promotion not in ("force-opaque", "force-transparent", "nearest"):
        fail(f"--promotion is force-opaque, force-transparent or nearest, not {promotion!r}", code=2)
    modes: Any = None
    if address is not None:
        parts = address.split(",")
        if len(parts) > 2 or any(p not in omm.ADDRESS_MODES for p in parts):
            fail(f"--address takes one or two of {', '.join(omm.ADDRESS_MODES)} (u,v), not {address!r}", code=2)
        modes = (parts[0], parts[-1])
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
        asset = omm_assets.bake_asset(
            mesh,
            texture=texture,
            level=level,
            auto=auto,
            texels_per_microtri=texels,
            max_level=max_level,
            format=fmt,
            cutoff=cutoff,
            compare=cast(Literal["gt", "ge"] | None, compare),
            filter=cast(Literal["linear", "nearest"] | None, filt),
            address=modes,
            promotion=cast(Literal["force-opaque", "force-transparent", "nearest"], promotion),
            include_blend=include_blend,
            mips=mips,
            max_array_bytes=budget,
            special_indices=not no_special,
            dedup=not no_dedup,
            threads=threads,
            progress=progress,
        )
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
