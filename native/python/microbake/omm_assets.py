"""Opacity micromaps from asset files: glTF/GLB (per MASK primitive) or OBJ + texture.

glTF: each primitive whose material has alphaMode MASK (BLEND too with
``include_blend``, at cutoff 0.5 by convention) is baked from its baseColorTexture's alpha
times baseColorFactor's alpha, through the TEXCOORD set the texture names (or its
KHR_texture_transform override), with the transform applied, the sampler's wrap modes and
filter, and the material's alphaCutoff (default 0.5) compared with glTF's ">=". v = 0 is
the image's top row. OBJ: v = 0 is the bottom row (OBJ's convention), so v is flipped;
the texture comes separately (``mtllib`` is never followed, so an OBJ names no file we
read); defaults are cutoff 0.5 and ">". A glTF's uris resolve inside its folder only
(:func:`microbake.gltf.resolve_uri`).

Outputs: the input glTF with ``EXT_mesh_opacity_micromap`` added (.gltf or .glb), a
``.bary`` (one group per baked primitive), the raw API arrays, a PNG preview, stats.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from microbake import _native, gltf, images, obj, omm
from microbake.errors import LimitExceeded

__all__ = [
    "EXTENSION",
    "MAX_TRIANGLES",
    "AssetBake",
    "BakedPrimitive",
    "bake_asset",
    "read_obj",
    "render_preview",
    "write_raw",
]

EXTENSION = "EXT_mesh_opacity_micromap"
MAX_TRIANGLES = 1 << 24  # default of bake_asset's and read_obj's max_triangles
_WRAP = {10497: "wrap", 33071: "clamp", 33648: "mirror"}
_NEAREST_FILTERS = {9728, 9984, 9986}  # NEAREST, NEAREST_MIPMAP_NEAREST, NEAREST_MIPMAP_LINEAR


@dataclasses.dataclass
class BakedPrimitive:
    """One baked primitive: where it is (glTF mesh / primitive index; 0, 0 for OBJ), its
    material and what was baked from what."""

    mesh: int
    primitive: int
    name: str
    material: str | None
    alpha_mode: str
    cutoff: float
    compare: str
    texture: str
    bake: omm.Bake
    uvs: npt.NDArray[np.float32]
    indices: npt.NDArray[np.uint32]
    alpha_shape: tuple[int, int]


@dataclasses.dataclass
class AssetBake:
    source: Path
    kind: Literal["gltf", "obj"]
    document: gltf.Document | None
    primitives: list[BakedPrimitive]
    warnings: list[str]

    def stats(self) -> dict[str, Any]:
        per = []
        total = {"array_bytes": 0, "omm_count": 0, "triangles": 0, "micro_triangles": 0, "known": 0}
        for p in self.primitives:
            s = p.bake.stats()
            per.append(
                {
                    "mesh": p.mesh,
                    "primitive": p.primitive,
                    "name": p.name,
                    "material": p.material,
                    "alpha_mode": p.alpha_mode,
                    "cutoff": p.cutoff,
                    "compare": p.compare,
                    **s,
                }
            )
            total["array_bytes"] += s["array_bytes"]
            total["omm_count"] += s["omm_count"]
            total["triangles"] += s["triangles"]
            total["micro_triangles"] += s["micro_triangles"]
            total["known"] += round(s["known_coverage"] * s["micro_triangles"])
        mt = total.pop("micro_triangles")
        known = total.pop("known")
        return {
            "source": str(self.source),
            "primitives": per,
            **total,
            "known_coverage": known / mt if mt else 0.0,
            "warnings": self.warnings,
        }

    @property
    def has_omms(self) -> bool:
        """Some primitive has an OMM (else every triangle is a special index: no .bary)."""
        return any(p.bake.omm_count for p in self.primitives)

    def to_bary(self) -> bytes:
        """The .bary; :class:`omm.OmmError` (``omm.NOTHING_TO_STORE``) when every triangle
        is uniform."""
        return omm.to_bary([p.bake for p in self.primitives])

    def to_gltf(self) -> gltf.Document:
        """The input document with the extension: one micromap per baked primitive that has
        an OMM. A primitive whose triangles are all special indices has no micromap of its
        own: its ``micromapIndices`` hold only special indices, so no record is ever read,
        and its ``micromap`` (required by the extension) names the first micromap of the
        document, or, when no primitive has an OMM, one shared placeholder micromap holding
        a single level-0 block (a bufferView is never empty; no triangle refers to it)."""
        if self.document is None:
            raise omm.OmmError("glTF output needs a glTF input (this one is an OBJ): write a .bary instead")
        doc = gltf.Document(
            json.loads(json.dumps(self.document.json)),
            [bytearray(b) for b in self.document.buffers],
            self.document.base,
            self.document.name,
            self.document.max_bytes,
        )
        root = doc.json.setdefault("extensions", {}).setdefault(EXTENSION, {})
        micromaps = root.setdefault("micromaps", [])
        first = len(micromaps)  # the micromap of every primitive without an OMM
        if self.primitives and not self.has_omms:  # every primitive uniform: a placeholder
            fmt = self.primitives[0].bake.block_format
            micromaps.append(
                {
                    "data": doc.add_data(bytes(4)),
                    "triangles": doc.add_data(struct.pack("<IHH", 0, 0, fmt)),
                    "usageCounts": [1],
                    "usageLevels": [0],
                    "usageFormats": [fmt],
                    "name": "unused: every triangle of the primitives naming it is a special index",
                }
            )
        for p in self.primitives:
            b = p.bake
            index = first
            if b.omm_count:
                usage = b.array_usage()
                entry: dict[str, Any] = {
                    "data": doc.add_data(b.array),
                    "triangles": doc.add_data(b.descriptor_bytes()),
                    "usageCounts": [int(x) for x in usage["count"]],
                    "usageLevels": [int(x) for x in usage["subdivision_level"]],
                    "usageFormats": [int(x) for x in usage["format"]],
                    "name": f"{p.name} ({p.material})",
                }
                micromaps.append(entry)
                index = len(micromaps) - 1
            small = b.index_format == 16
            view = doc.add_data(b.index_buffer())
            acc = doc.add_accessor(view, 5122 if small else 5124, len(b.indices))
            prim = doc.json["meshes"][p.mesh]["primitives"][p.primitive]
            prim.setdefault("extensions", {})[EXTENSION] = {"micromap": index, "micromapIndices": acc}
        doc.use_extension(EXTENSION)
        return doc

    def write(self, path: str | os.PathLike[str]) -> list[Path]:
        """.gltf / .glb (the extended input) or .bary, by the suffix."""
        p = Path(path)
        suffix = p.suffix.lower()
        if suffix == ".bary":
            gltf.atomic_write(p, self.to_bary())
            return [p]
        if suffix in (".gltf", ".glb"):
            return self.to_gltf().save(p)
        raise omm.OmmError(f"cannot write {p}: the output must end in .gltf, .glb or .bary")


def read_obj(
    path: str | os.PathLike[str], *, max_triangles: int = MAX_TRIANGLES
) -> tuple[npt.NDArray[np.uint32], npt.NDArray[np.float32]]:
    """(triangles over texture-coordinate ids, texture coordinates with v flipped to glTF's),
    from :func:`microbake.obj.read_obj`. More than ``max_triangles`` triangles:
    :class:`~microbake.errors.LimitExceeded`."""
    try:
        mesh = obj.read_obj(path, max_triangles=max_triangles)
    except obj.ObjError as e:
        raise omm.OmmError(str(e)) from None
    if mesh.texcoords is None or not len(mesh.uvs):
        raise omm.OmmError(f"{path}: the mesh has no texture coordinates (faces need v/vt indices)")
    uv = mesh.uvs.copy()
    uv[:, 1] = 1.0 - uv[:, 1]
    return mesh.texcoords, uv


def _texture_transform(uv: npt.NDArray[np.float32], tt: dict[str, Any]) -> npt.NDArray[np.float32]:
    ox, oy = tt.get("offset", [0.0, 0.0])
    sx, sy = tt.get("scale", [1.0, 1.0])
    r = float(tt.get("rotation", 0.0))
    c, s = math.cos(r), math.sin(r)
    u, v = uv[:, 0].astype(np.float64) * sx, uv[:, 1].astype(np.float64) * sy
    return np.stack([c * u + s * v + ox, -s * u + c * v + oy], axis=1).astype(np.float32)


def bake_asset(
    mesh: str | os.PathLike[str],
    *,
    texture: str | os.PathLike[str] | None = None,
    level: int | None = None,
    auto: bool = False,
    texels_per_microtri: float = 2.0,
    max_level: int = 8,
    include_blend: bool = False,
    mips: int = 1,
    max_array_bytes: int | None = None,
    progress: Callable[[float, int, str], None] | None = None,
    max_pixels: int = images.MAX_PIXELS,
    max_bytes: int = gltf.MAX_BYTES,
    max_triangles: int = MAX_TRIANGLES,
    **options: Any,
) -> AssetBake:
    """Bakes every eligible primitive of a glTF/GLB, or an OBJ with ``texture``.

    ``level`` (default 4) or ``auto`` (from texel density, see :func:`omm.auto_levels`);
    ``options``: :func:`omm.bake`'s (``format``, ``threads``, ...), where ``cutoff`` /
    ``compare`` / ``filter`` / ``address`` override what the file says (None: the file's).
    ``progress(done, total, what)``: ``done`` primitives of ``total`` (fractional while one
    bakes, from the baker's own counters), ``what`` the primitive.
    Limits, each checked before the allocation it bounds (:class:`~microbake.errors.LimitExceeded`):
    ``max_pixels`` per texture (from its header), ``max_bytes`` read from the glTF and its
    files, ``max_triangles`` over the primitives baked.
    """
    path = Path(mesh)
    if level is not None and not 0 <= level <= omm.MAX_LEVEL:
        raise omm.OmmError(f"subdivision level must be 0..{omm.MAX_LEVEL}, not {level}")
    omm.native_options(**options)  # unknown names and bad values fail before any file is read
    run = _Run(level, auto, texels_per_microtri, max_level, mips, max_array_bytes, progress, options)
    if path.suffix.lower() == ".obj":
        if texture is None:
            raise omm.OmmError(f"{path}: an OBJ needs --texture (the alpha image)")
        return _bake_obj(path, Path(texture), run, max_pixels, max_triangles)
    if path.suffix.lower() not in (".gltf", ".glb"):
        raise omm.OmmError(f"{path}: meshes are .gltf, .glb or .obj")
    return _bake_gltf(path, run, include_blend, max_pixels, max_bytes, max_triangles)


@dataclasses.dataclass(frozen=True)
class _Run:
    """What every primitive of one bake_asset call is baked with."""

    level: int | None
    auto: bool
    texels_per_microtri: float
    max_level: int
    mips: int
    max_array_bytes: int | None
    progress: Callable[[float, int, str], None] | None
    options: dict[str, Any]  # omm.bake's; None values: the file's

    def levels(self, idx: npt.NDArray[np.uint32], uv: npt.NDArray[np.float32], shape: tuple[int, ...]) -> Any:
        if self.auto:
            return omm.auto_levels(
                idx, uv, shape[1], shape[0], texels_per_microtri=self.texels_per_microtri, max_level=self.max_level
            )
        return 4 if self.level is None else self.level

    def chain(self, alpha: npt.NDArray[np.float32], exact_bytes: npt.NDArray[np.uint8] | None) -> list[Any]:
        """One 8-bit image: its bytes, compared with the cutoff exactly; else the float mips."""
        return [exact_bytes] if self.mips == 1 and exact_bytes is not None else images.mip_chain(alpha, self.mips)

    def bake(
        self, idx: Any, uv: Any, chain: list[Any], shape: tuple[int, ...], k: int, total: int, what: str, **file: Any
    ) -> omm.Bake:
        """Primitive k of total: the caller's options over the file's (``file``)."""
        given = {name: value for name, value in self.options.items() if value is not None}
        return omm.bake(
            idx,
            uv,
            chain,
            level=self.levels(idx, uv, shape),
            max_array_bytes=self.max_array_bytes,
            progress=_within(self.progress, k, total, what),
            **{**file, **given},
        )

    def report(self, done: float, total: int, what: str) -> None:
        if self.progress:
            self.progress(done, total, what)


def _bake_obj(path: Path, texture: Path, run: _Run, max_pixels: int, max_triangles: int) -> AssetBake:
    """An OBJ and its texture: one primitive; the baker's defaults where the caller gave none."""
    warnings: list[str] = []
    idx, uv = read_obj(path, max_triangles=max_triangles)
    a = images.load_alpha(texture, max_pixels=max_pixels)
    if not a.has_alpha:
        warnings.append(f"{texture}: the texture has no alpha channel; the result is fully opaque")
    run.report(0, 1, path.name)
    b = run.bake(idx, uv, run.chain(a.alpha, a.alpha_u8), a.alpha.shape, 0, 1, path.name)
    run.report(1, 1, path.name)
    _nonfinite_warning(b, path.name, warnings)
    cutoff = run.options.get("cutoff")
    compare = run.options.get("compare")
    single = BakedPrimitive(
        0,
        0,
        path.stem,
        None,
        "MASK",
        omm.DEFAULTS["cutoff"] if cutoff is None else cutoff,
        omm.DEFAULTS["compare"] if compare is None else compare,
        str(texture),
        b,
        uv,
        idx,
        a.alpha.shape,
    )
    return AssetBake(path, "obj", None, [single], warnings)


def _gltf_jobs(
    path: Path, js: dict[str, Any], include_blend: bool, max_triangles: int, warnings: list[str]
) -> list[tuple[int, int, dict[str, Any], dict[str, Any]]]:
    """(mesh, primitive, its JSON, its material) of every primitive to bake, from the JSON
    alone: the triangle limit is checked before any accessor is read."""
    jobs: list[tuple[int, int, dict[str, Any], dict[str, Any]]] = []
    for mi, m in enumerate(js.get("meshes", [])):
        for pi, prim in enumerate(m.get("primitives", [])):
            if "material" not in prim:
                continue
            mat = js["materials"][prim["material"]]
            mode = mat.get("alphaMode", "OPAQUE")
            where = f"mesh {mi} ({m.get('name', '')}) primitive {pi}, material {mat.get('name', prim['material'])!r}"
            if mode == "BLEND" and not include_blend:
                warnings.append(f"{where}: alphaMode BLEND is not baked (use --include-blend)")
                continue
            if mode not in ("MASK", "BLEND"):
                continue
            if prim.get("mode", 4) != 4:
                warnings.append(f"{where}: mode {prim.get('mode')} is not TRIANGLES; skipped")
                continue
            jobs.append((mi, pi, prim, mat))
    triangles = 0
    for _mi, _pi, prim, _mat in jobs:
        ref = prim["indices"] if "indices" in prim else prim.get("attributes", {}).get("POSITION")
        triangles += js["accessors"][ref]["count"] // 3 if ref is not None else 0
    if triangles > max_triangles:
        raise _too_many(path, max_triangles)
    if not jobs:
        warnings.append(f"{path}: no primitive with alphaMode MASK" + ("" if include_blend else " (BLEND skipped)"))
    return jobs


def _primitive_mesh(
    path: Path, doc: gltf.Document, prim: dict[str, Any], tex_ref: dict[str, Any] | None, where: str
) -> tuple[npt.NDArray[np.uint32], npt.NDArray[np.float32]]:
    """(triangles, UVs) of a primitive: the TEXCOORD set its texture names, transformed."""
    tt = (tex_ref or {}).get("extensions", {}).get("KHR_texture_transform", {})
    set_index = int(tt.get("texCoord", (tex_ref or {}).get("texCoord", 0)))
    attr = f"TEXCOORD_{set_index}"
    if attr not in prim.get("attributes", {}):
        raise omm.OmmError(f"{path}: {where} has no {attr} (no UVs to bake over)")
    uv = np.asarray(doc.accessor(prim["attributes"][attr], "VEC2"), np.float32).reshape(-1, 2)
    if tt:
        uv = _texture_transform(uv, tt)
    if "indices" in prim:
        flat = np.asarray(doc.accessor(prim["indices"], "SCALAR"), np.int64).reshape(-1)
    else:
        flat = np.arange(len(uv), dtype=np.int64)
    return flat[: len(flat) // 3 * 3].reshape(-1, 3).astype(np.uint32), uv


def _sampler(js: dict[str, Any], t: dict[str, Any]) -> dict[str, Any]:
    """The texture's sampler as bake options: address modes and filter."""
    sampler = js.get("samplers", [])[t["sampler"]] if "sampler" in t else {}
    return {
        "address_u": _WRAP.get(sampler.get("wrapS", 10497), "wrap"),
        "address_v": _WRAP.get(sampler.get("wrapT", 10497), "wrap"),
        "filter": "nearest" if sampler.get("magFilter") in _NEAREST_FILTERS else "linear",
    }


def _bake_gltf(
    path: Path, run: _Run, include_blend: bool, max_pixels: int, max_bytes: int, max_triangles: int
) -> AssetBake:
    """Every MASK (and, with include_blend, BLEND) primitive: alpha from its material."""
    warnings: list[str] = []
    doc = gltf.load(path, max_bytes=max_bytes)
    js = doc.json
    jobs = _gltf_jobs(path, js, include_blend, max_triangles, warnings)
    cache: dict[tuple[int, int | None], images.Alpha] = {}
    baked: list[BakedPrimitive] = []
    for k, (mi, pi, prim, mat) in enumerate(jobs):
        where = f"mesh {mi} primitive {pi}"
        run.report(k, len(jobs), where)
        pbr = mat.get("pbrMetallicRoughness", {})
        factor = float(pbr.get("baseColorFactor", [1, 1, 1, 1])[3])
        tex_ref = pbr.get("baseColorTexture")
        idx, uv = _primitive_mesh(path, doc, prim, tex_ref, where)
        sampler: dict[str, Any] = {"address_u": "wrap", "address_v": "wrap", "filter": "linear"}
        tex_name = "(no texture: baseColorFactor alpha)"
        exact_bytes = None
        if tex_ref is not None:
            t = js["textures"][tex_ref["index"]]
            if "source" not in t:
                raise omm.OmmError(f"{path}: texture {tex_ref['index']} has no source image (an extension image?)")
            sampler = _sampler(js, t)
            a = _texture_alpha(doc, t["source"], cache, max_pixels)
            tex_name = a.source
            if not a.has_alpha and mat.get("alphaMode") == "MASK":
                warnings.append(
                    f"{where}: the MASK material's texture {a.source} has no alpha channel; alpha is the"
                    f" baseColorFactor alone ({factor}), so the result is uniform"
                )
            alpha = a.alpha * np.float32(factor) if factor != 1.0 else a.alpha
            exact_bytes = a.alpha_u8 if factor == 1.0 else None
        else:
            alpha = np.full((1, 1), factor, np.float32)
        cutoff = run.options.get("cutoff")
        if cutoff is None:
            cutoff = 0.5 if mat.get("alphaMode") == "BLEND" else float(mat.get("alphaCutoff", 0.5))
        compare = run.options.get("compare") or "ge"
        if run.options.get("address") is not None:  # the caller's modes replace the sampler's
            sampler.pop("address_u"), sampler.pop("address_v")
        chain = run.chain(alpha, exact_bytes)
        b = run.bake(idx, uv, chain, alpha.shape, k, len(jobs), where, **sampler, cutoff=cutoff, compare=compare)
        _nonfinite_warning(b, where, warnings)
        name = js["meshes"][mi].get("name", f"mesh{mi}")
        baked.append(
            BakedPrimitive(
                mi,
                pi,
                name,
                mat.get("name"),
                mat.get("alphaMode", "OPAQUE"),
                cutoff,
                compare,
                tex_name,
                b,
                uv,
                idx,
                alpha.shape,
            )
        )
    run.report(len(jobs), len(jobs), "done")
    return AssetBake(path, "gltf", doc, baked, warnings)


def _texture_alpha(
    doc: gltf.Document, source: int, cache: dict[tuple[int, int | None], images.Alpha], max_pixels: int
) -> images.Alpha:
    """The alpha of image ``source`` (read once per call)."""
    key = (source, None)
    if key not in cache:
        on_disk = doc.image_file(source)
        if on_disk is not None:
            cache[key] = images.load_alpha(on_disk, max_pixels=max_pixels)
        else:
            data, suffix, name = doc.image(source)
            cache[key] = images.load_alpha_bytes(data, suffix, name, max_pixels=max_pixels)
    return cache[key]


def _too_many(path: Any, max_triangles: int) -> LimitExceeded:
    return LimitExceeded(
        f"{path}: more than the limit of {max_triangles} triangles (max_triangles)", "max_triangles", max_triangles
    )


def _within(
    progress: Callable[[float, int, str], None] | None, k: int, total: int, what: str
) -> Callable[[int, int], None] | None:
    """The baker's (done, total) micro-triangle counters as progress through primitive k."""
    if progress is None:
        return None

    def report(done: int, of: int) -> None:
        progress(k + done / max(of, 1), total, what)

    return report


def _nonfinite_warning(b: omm.Bake, where: str, warnings: list[str]) -> None:
    if b.nonfinite_triangles:
        warnings.append(f"{where}: {b.nonfinite_triangles} triangles have NaN/Inf UVs (special index -4)")


def write_raw(asset: AssetBake, directory: str | os.PathLike[str]) -> list[Path]:
    """Per primitive, the API-ready arrays: ``<n>.array.bin``, ``<n>.descriptors.bin``
    (8-byte records), ``<n>.indices.bin`` (int16 or int32), ``<n>.array_usage.bin`` and
    ``<n>.index_usage.bin`` (12-byte VkMicromapUsage records), and ``<n>.json``."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for k, p in enumerate(asset.primitives):
        stem = f"{k:03d}_mesh{p.mesh}_prim{p.primitive}"
        b = p.bake
        files = {
            "array.bin": b.array,
            "descriptors.bin": b.descriptor_bytes(),
            "indices.bin": b.index_buffer(),
            "array_usage.bin": b.array_usage().tobytes(),
            "index_usage.bin": b.index_usage().tobytes(),
        }
        for name, data in files.items():
            (d / f"{stem}.{name}").write_bytes(data)
            out.append(d / f"{stem}.{name}")
        meta = {
            "mesh": p.mesh,
            "primitive": p.primitive,
            "index_format": b.index_format,
            "format": b.format,
            "cutoff": p.cutoff,
            "compare": p.compare,
            **b.stats(),
        }
        (d / f"{stem}.json").write_text(json.dumps(meta, indent=2))
        out.append(d / f"{stem}.json")
    return out


# RGBA per preview pixel value: nothing (transparent), T dark grey, O light grey, UT orange, UO blue
_COLOURS = np.array(
    [[0, 0, 0, 0], [20, 20, 20, 255], [240, 240, 240, 255], [235, 120, 30, 255], [40, 130, 235, 255]], np.uint8
)


def render_preview(asset: AssetBake, *, size: int = 1024, threads: int = 1) -> npt.NDArray[np.uint8]:
    """(size, size, 4) RGBA of the states over the UV square [0, 1)^2 (each triangle moved
    by whole tiles to its centroid's): T dark grey, O light grey, UT orange, UO blue, transparent
    where no triangle is; row 0 is v = 0 (the texture's top row). Each pixel shows the
    micro-triangle under its centre; where triangles overlap, the later one (primitives in
    order) is shown. Rasterised natively (``microbake/omm_preview.h`` states the rule); the
    image does not depend on ``threads``."""
    if not 1 <= size <= _native.MAX_PREVIEW_SIZE:
        raise omm.OmmError(f"preview size must be 1..{_native.MAX_PREVIEW_SIZE}, not {size}")
    prims = [
        (
            np.ascontiguousarray(p.indices, np.uint32).reshape(-1),
            np.ascontiguousarray(p.uvs, np.float32).reshape(-1),
            np.ascontiguousarray(p.bake.indices, np.int32),
            np.ascontiguousarray(p.bake.descriptors).view(np.uint8).reshape(-1),
            np.frombuffer(p.bake.array, np.uint8),
        )
        for p in asset.primitives
    ]
    raster = _native.omm_render_preview(prims, size, threads)
    # one uint32 per RGBA pixel: a table lookup (np.take) is the fast path for the colours
    rgba = np.take(_COLOURS.view(np.uint32).reshape(-1), raster)
    out: npt.NDArray[np.uint8] = rgba.view(np.uint8).reshape(size, size, 4)
    return out
