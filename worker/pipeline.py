"""Plain pipeline functions: inputs on disk -> outputs in memory. No Celery, no database.

Each job kind is one function taking the job's input files (already fetched into a work
folder), its normalised params and a progress callback, and returning the outputs (name,
bytes, media type, per-artifact stats and validation) plus the job's stats and validation.
Bad input raises :class:`JobInputError`, an :class:`~microbake.errors.InputError` (the job
fails with that message); anything else is a bug or a transient fault and is left to the
caller.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
import zipfile
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from typing import Any

from pydantic import ValidationError

from microbake import bary, dmm, gltf, images, omm, omm_assets
from microbake.api.models import OmmParams
from microbake.cancel import CancelToken
from microbake.errors import InputError, LimitExceeded
from microbake.service.config import Settings, default

__all__ = ["InputLimits", "JobInputError", "Output", "Result", "run_pipeline"]

Progress = Callable[[float, str], None]


class JobInputError(InputError):
    """The job's inputs or params cannot be baked; the message says why."""


@dataclasses.dataclass(frozen=True)
class InputLimits:
    """How large an input may get once unpacked or decoded; each is checked before the
    allocation it bounds. The defaults are the settings' (one source: service/config.py)."""

    max_unpacked_bytes: int = default("max_unpacked_bytes")  # a zip's members together; a glTF and its files
    max_zip_members: int = default("max_zip_members")
    max_image_pixels: int = default("max_image_pixels")  # per texture, from its header
    max_triangles: int = default("max_triangles")

    @classmethod
    def from_settings(cls, settings: Settings) -> InputLimits:
        return cls(**{f.name: getattr(settings, f.name) for f in dataclasses.fields(cls)})

    def exceeded(self, e: LimitExceeded) -> JobInputError:
        """The library's message, plus the setting that raises the limit."""
        setting = {"max_bytes": "max_unpacked_bytes", "max_pixels": "max_image_pixels"}.get(e.limit, e.limit)
        return JobInputError(f"{e}; the setting {setting} (MICROBAKE_{setting.upper()}) raises it")


def _too_large(what: str, limit: int, setting: str) -> JobInputError:
    return JobInputError(
        f"{what}, more than the limit of {limit}; the setting {setting} (MICROBAKE_{setting.upper()}) raises it"
    )


def _extract(archive: Path, name: str, dst_root: Path, limits: InputLimits) -> None:
    """Every member of a zip under ``dst_root``: at most ``max_zip_members`` members and
    ``max_unpacked_bytes`` bytes, checked on the declared sizes first and again on the bytes
    as they are written (a declared size can lie)."""
    budget = limits.max_unpacked_bytes
    try:
        with zipfile.ZipFile(archive) as z:
            members = [i for i in z.infolist() if not i.is_dir()]
            if len(members) > limits.max_zip_members:
                raise _too_large(f"{name}: {len(members)} members", limits.max_zip_members, "max_zip_members")
            declared = sum(i.file_size for i in members)
            if declared > budget:
                raise _too_large(f"{name}: {declared} bytes unpacked", budget, "max_unpacked_bytes")
            for info in members:
                dst = _safe_path(dst_root, info.filename)
                dst.parent.mkdir(parents=True, exist_ok=True)
                with z.open(info) as src, open(dst, "wb") as out:
                    while chunk := src.read(1 << 20):
                        budget -= len(chunk)
                        if budget < 0:
                            raise _too_large(
                                f"{name}: more bytes unpacked", limits.max_unpacked_bytes, "max_unpacked_bytes"
                            )
                        out.write(chunk)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, NotImplementedError) as e:
        raise JobInputError(f"{name}: not a readable zip archive ({e})") from None


@dataclasses.dataclass
class Output:
    name: str
    data: bytes
    media_type: str
    stats: dict[str, Any] | None = None
    validation: dict[str, Any] | None = None


@dataclasses.dataclass
class Result:
    outputs: list[Output]
    stats: dict[str, Any]
    validation: dict[str, Any]
    micro_triangles: int = 0
    bake_seconds: float = 0.0


def _validation(data: bytes) -> dict[str, Any]:
    problems = bary.validate(data)
    errors = [p for p in problems if p.severity == "error"]
    return {"valid": not errors, "strict_valid": not problems, "problems": [p.to_dict() for p in problems]}


def _safe_path(root: Path, relative: str) -> Path:
    p = PurePosixPath(relative)
    if p.is_absolute() or ".." in p.parts or not p.parts:
        raise JobInputError(f"input file name {relative!r} must be a relative path inside the folder")
    return root.joinpath(*p.parts)


def _input_names(text: str, work: Path, files: dict[Path, str]) -> str:
    """``text`` with every path under the job's work folder written as the input's own name
    (``scene/leaf.png`` inside a zip, the asset's file name otherwise): a problem or a
    warning never shows the server's data folder."""
    for path, name in files.items():
        text = text.replace(str(path), name)
    for root in (work / "src", work):
        text = text.replace(f"{root}{os.sep}", "").replace(str(root), ".")
    return text


def _omm_params(params: dict[str, Any]) -> OmmParams:
    """The job's params as the model spells them (the worker's own, ``_threads``, aside):
    every option reaches the baker by its name there."""
    try:
        return OmmParams.model_validate({k: v for k, v in params.items() if not k.startswith("_")})
    except ValidationError as e:
        raise JobInputError(f"params: {e.errors()[0]['loc']}: {e.errors()[0]['msg']}") from None


def _omm(
    files: dict[str, Path],
    names: dict[str, str],
    params: dict[str, Any],
    work: Path,
    progress: Progress,
    limits: InputLimits,
) -> Result:
    mesh, name = files["mesh"], names["mesh"]
    suffix = PurePosixPath(name).suffix.lower()
    src = work / "src"
    src.mkdir(exist_ok=True)
    texture = None
    if suffix == ".zip":
        _extract(mesh, name, src, limits)
        found = sorted(p for p in src.rglob("*") if p.suffix.lower() in (".gltf", ".glb"))
        if not found:
            raise JobInputError(f"{name}: the archive holds no .gltf or .glb")
        path = min(found, key=lambda p: (len(p.parts), str(p)))
    elif suffix in (".glb", ".gltf", ".obj"):
        path = src / PurePosixPath(name).name
        mesh.rename(path)  # the fetched inputs are this job's own files: moved, not copied
        for rel, f in files.items():
            if rel.startswith("files/"):
                dst = _safe_path(src, rel[len("files/") :])
                dst.parent.mkdir(parents=True, exist_ok=True)
                f.rename(dst)
        if suffix == ".obj":
            if "texture" not in files:
                raise JobInputError("an OBJ mesh needs a texture input")
            texture = src / ("texture" + PurePosixPath(names["texture"]).suffix.lower())
            files["texture"].rename(texture)
    else:
        raise JobInputError(f"{name}: an omm mesh is a .glb, .gltf, .zip (of a glTF folder) or .obj")
    progress(0.1, "baking")

    def local(text: str) -> str:
        return _input_names(text, work, {path: name, **({texture: names["texture"]} if texture else {})})

    t0 = time.perf_counter()
    try:
        asset = omm_assets.bake_asset(
            path,
            texture=texture,
            **_omm_params(params).model_dump(),
            threads=params.get("_threads", 1),
            progress=lambda done, total, what: progress(0.1 + 0.7 * done / max(total, 1), f"baking {what}"),
            max_pixels=limits.max_image_pixels,
            max_bytes=limits.max_unpacked_bytes,
            max_triangles=limits.max_triangles,
        )
    except LimitExceeded as e:
        raise JobInputError(local(str(limits.exceeded(e)))) from None
    except InputError as e:  # every reader's error (OmmError, GltfError, ImageError...)
        raise JobInputError(local(str(e))) from None
    bake_seconds = time.perf_counter() - t0
    if not asset.primitives:
        raise JobInputError(local(f"{name}: nothing to bake ({'; '.join(asset.warnings) or 'no MASK primitive'})"))
    progress(0.85, "writing outputs")
    stem = PurePosixPath(name).stem
    stats = asset.stats()
    stats["source"] = name
    stats["warnings"] = [local(w) for w in stats["warnings"]]
    outputs = []
    glb_validation = None
    if asset.kind == "gltf":
        glb = asset.to_gltf().to_glb()
        glb_validation = gltf.check(glb)  # what the file holds, read back: it can fail
        outputs.append(Output(f"{stem}.omm.glb", glb, "model/gltf-binary", stats, glb_validation))
    if asset.has_omms:
        bary_bytes = asset.to_bary()
        bary_validation = _validation(bary_bytes)
        outputs.append(Output(f"{stem}.bary", bary_bytes, "model/vnd.bary", stats, bary_validation))
        validation = {**bary_validation, "glb": glb_validation}
        if glb_validation is not None and not glb_validation["valid"]:
            validation["valid"] = validation["strict_valid"] = False
    else:  # a .bary without triangles is invalid: the index buffers are the whole answer
        where = "the .omm.glb carries the special indices" if asset.kind == "gltf" else "see stats.json"
        stats["warnings"] = [*stats["warnings"], f"no .bary written: {omm.NOTHING_TO_STORE}; {where}"]
        if glb_validation is not None:
            ok = glb_validation["valid"]
            validation = {"valid": ok, "strict_valid": ok, "problems": glb_validation["problems"], "bary": None}
            validation["glb"] = glb_validation
        else:  # an OBJ whose triangles are all uniform: no micromap file to check
            validation = {"valid": None, "strict_valid": None, "problems": [], "bary": None, "glb": None}
    preview_path = work / "preview.png"
    images.save_png(preview_path, omm_assets.render_preview(asset, size=512, threads=params.get("_threads", 1)))
    outputs.append(Output("preview.png", preview_path.read_bytes(), "image/png"))
    outputs.append(Output("stats.json", json.dumps(stats, indent=2).encode(), "application/json"))
    mt = sum(sum(p.bake.state_counts) for p in asset.primitives)  # stats()'s micro_triangles
    return Result(outputs, stats, validation, micro_triangles=mt, bake_seconds=bake_seconds)


def _dmm(
    files: dict[str, Path],
    names: dict[str, str],
    params: dict[str, Any],
    progress: Progress,
    cancel: CancelToken | None = None,
) -> Result:
    data = files["bary"].read_bytes()
    mesh = None
    if "mesh" in files:
        mesh_path = files["mesh"].with_name("mesh" + PurePosixPath(names["mesh"]).suffix.lower())
        files["mesh"].rename(mesh_path)  # the reader goes by the suffix
        try:
            mesh = dmm.read_mesh_triangles(str(mesh_path))
        except InputError as e:
            reason = _input_names(str(e), mesh_path.parent, {mesh_path: names["mesh"]})
            raise JobInputError(f"{names['mesh']}: not a usable mesh ({reason})") from None
    progress(0.1, "compressing")
    t0 = time.perf_counter()
    try:
        out, stats = dmm.compress_bary(
            data,
            mesh=mesh,
            min_psnr=50.0 if params["psnr"] is None else params["psnr"],
            max_error=params["max_error"],
            formats=params["formats"],
            lossless_boundary=params["lossless_boundary"],
            strategy=params["strategy"],
            mips=params.get("mips", False),
            threads=params.get("_threads", 1),
            cancel=cancel,
        )
    except ValueError as e:  # InputError (DmmError, BaryError, DispC1Error) or a native ValueError
        raise JobInputError(f"{names['bary']}: {e}") from None
    seconds = time.perf_counter() - t0
    validation = _validation(out)
    stem = PurePosixPath(names["bary"]).stem
    outputs = [
        Output(f"{stem}.dispc1.bary", out, "model/vnd.bary", stats, validation),
        Output("stats.json", json.dumps(stats, indent=2).encode(), "application/json"),
    ]
    return Result(outputs, stats, validation, bake_seconds=seconds)


def _validate(files: dict[str, Path], names: dict[str, str], params: dict[str, Any]) -> Result:
    data = files["bary"].read_bytes()
    v = _validation(data)
    stats: dict[str, Any] = {"bytes": len(data)}
    with contextlib.suppress(bary.BaryError):
        stats.update(bary.summary(bary.from_bytes(data)))
    ok = v["strict_valid"] if params["strict"] else v["valid"]
    if "mesh" in files:  # the mesh it belongs to: one bary triangle (or mapping) per mesh triangle
        mesh_path = files["mesh"].with_name("mesh" + PurePosixPath(names["mesh"]).suffix.lower())
        files["mesh"].rename(mesh_path)
        try:
            mesh_triangles = len(dmm.read_mesh_triangles(str(mesh_path)))
        except InputError as e:
            reason = _input_names(str(e), mesh_path.parent, {mesh_path: names["mesh"]})
            raise JobInputError(f"{names['mesh']}: not a usable mesh ({reason})") from None
        bary_triangles: int | None = None
        if v["valid"]:
            f = bary.from_bytes(data)
            mapping, tris = f.array("MeshTriangleMappings"), f.triangles
            bary_triangles = len(mapping) if mapping is not None else len(tris) if tris is not None else 0
        matches = bary_triangles == mesh_triangles
        v["mesh"] = {"triangles": mesh_triangles, "bary_triangles": bary_triangles, "matches": matches}
        ok = ok and matches
    v["passed"] = ok
    return Result([Output("validation.json", json.dumps(v, indent=2).encode(), "application/json")], stats, v)


def run_pipeline(
    kind: str,
    files: dict[str, Path],
    names: dict[str, str],
    params: dict[str, Any],
    work: Path,
    progress: Progress,
    limits: InputLimits | None = None,
    cancel: CancelToken | None = None,
) -> Result:
    """``files``: input role -> local path (glTF side files as ``files/<relative uri>``);
    ``names``: role -> the asset's file name; ``limits``: how large inputs may get.
    ``cancel`` stops a running native bake (the omm bake also stops when ``progress``
    raises); either way ``microbake.errors.Canceled`` or the progress callback's exception
    comes out."""
    limits = limits or InputLimits()
    if kind == "omm":
        if "mesh" not in files:
            raise JobInputError("an omm job needs inputs.mesh")
        return _omm(files, names, params, work, progress, limits)
    if kind == "dmm-compress":
        if "bary" not in files:
            raise JobInputError("a dmm-compress job needs inputs.bary")
        return _dmm(files, names, params, progress, cancel)
    if kind == "validate":
        if "bary" not in files:
            raise JobInputError("a validate job needs inputs.bary")
        return _validate(files, names, params)
    raise JobInputError(f"unknown job kind {kind!r}")
