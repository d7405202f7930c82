"""DispC1 block-compressed displacement: bit-exact decoder, encoders, watertight mesh codec.

Values are UNORM11 (0..2047) as ``uint16``. Layouts are ``"bird"`` (the bird curve, as
stored) or ``"umajor"``. Normative description: ``shared/spec/dispc1.md``.

>>> block, decoded, sse = dispc1.encode_block(3, 5, values)          # one lvl5 block
>>> mesh = dispc1.compress_mesh(indices, levels, values, min_psnr=50)  # a whole mesh
>>> dispc1.decompress_mesh(levels, mesh.data, mesh.byte_offsets, mesh.block_formats)
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Iterable, Sequence
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from microbake import _native, _threads
from microbake.cancel import CancelToken
from microbake.errors import InputError

__all__ = [
    "BlockFormat",
    "CompressedMesh",
    "DispC1Error",
    "block_bytes",
    "block_count",
    "block_level",
    "compress_mesh",
    "decode_block",
    "decode_triangle",
    "decompress_mesh",
    "encode_block",
    "encode_triangle",
    "parse_formats",
    "stats",
    "triangle_bytes",
]

LayoutName = Literal["bird", "umajor"]
StrategyName = Literal["reference", "optimized"]
_LAYOUTS = {"umajor": _native.DispC1Layout.UMajor, "bird": _native.DispC1Layout.BirdCurve}
_STRATEGIES = {"reference": _native.DispC1Strategy.Reference, "optimized": _native.DispC1Strategy.Optimized}


class BlockFormat(enum.IntEnum):
    LVL3_PACK512 = 1
    LVL4_PACK1024 = 2
    LVL5_PACK1024 = 3


_FORMAT_NAMES = {"lvl3": BlockFormat.LVL3_PACK512, "lvl4": BlockFormat.LVL4_PACK1024, "lvl5": BlockFormat.LVL5_PACK1024}


class DispC1Error(InputError):
    """Input the codec cannot take (levels, sizes, neighbours more than one level apart);
    ``code``: the native ``DispC1MeshStatus`` when the mesh codec itself refused."""


def block_level(fmt: int) -> int:
    return int(BlockFormat(fmt)) + 2


def block_bytes(fmt: int) -> int:
    return 64 if BlockFormat(fmt) == BlockFormat.LVL3_PACK512 else 128


def block_count(fmt: int, level: int) -> int:
    return 1 << (2 * max(0, level - block_level(fmt)))


def triangle_bytes(fmt: int, level: int) -> int:
    return block_count(fmt, level) * block_bytes(fmt)


def parse_formats(names: str | Iterable[str | int] | None) -> int:
    """``"lvl5,lvl4,lvl3"`` (or format ids) -> the bit mask the codec takes."""
    if names is None:
        return 0b1110
    items = names.split(",") if isinstance(names, str) else list(names)
    mask = 0
    for item in items:
        key = item.strip().lower() if isinstance(item, str) else item
        fmt = _FORMAT_NAMES.get(key) if isinstance(key, str) else BlockFormat(key) if key in (1, 2, 3) else None
        if fmt is None:
            raise DispC1Error(f"unknown DispC1 format {item!r}: use lvl3, lvl4, lvl5")
        mask |= 1 << int(fmt)
    if not mask:
        raise DispC1Error("no DispC1 format given")
    return mask


def _u16(values: npt.ArrayLike) -> npt.NDArray[np.uint16]:
    arr = np.asarray(values)
    if arr.dtype == np.uint16:  # cannot be negative; the native code rejects values above 2047
        return np.ascontiguousarray(arr).reshape(-1)
    if arr.size and (arr.min() < 0 or arr.max() > 2047):
        raise DispC1Error("UNORM11 values must be in 0..2047")
    return np.ascontiguousarray(arr, dtype=np.uint16).reshape(-1)


def _call(fn: Any, *args: Any) -> Any:
    """A native call; argument errors and the codec's refusals as :class:`DispC1Error` (with
    the native reason code, if any); :class:`~microbake.errors.Canceled` as it is."""
    try:
        return fn(*args)
    except (ValueError, IndexError) as e:
        raise DispC1Error(str(e), code=getattr(e, "code", None)) from None


def decode_block(fmt: int, block: bytes, level: int | None = None) -> npt.NDArray[np.uint16]:
    """The ``vertex_count(level)`` values of one block, bird order (``level`` defaults to the block level).

    Below the block level the block decodes by NVIDIA's sub-level rule: the format's corrections
    with the shift fields chosen by ``level`` (``shared/spec/dispc1.md``, "Sub-level blocks").
    """
    lv = block_level(fmt) if level is None else int(level)
    return _call(_native.dispc1_decode_block, int(fmt), np.frombuffer(block, np.uint8), lv)  # type: ignore[no-any-return]


def encode_block(
    fmt: int, level: int, values: npt.ArrayLike, strategy: StrategyName = "optimized"
) -> tuple[bytes, npt.NDArray[np.uint16], int]:
    """One block from ``vertex_count(level)`` bird-order values: ``(block, decoded, sse)``."""
    e: _native.DispC1Encoded = _call(_native.dispc1_encode_block, int(fmt), level, _u16(values), _STRATEGIES[strategy])
    return e.data, e.decoded, e.sse


def decode_triangle(fmt: int, level: int, data: bytes, layout: LayoutName = "bird") -> npt.NDArray[np.uint16]:
    return _call(_native.dispc1_decode_triangle, int(fmt), level, np.frombuffer(data, np.uint8), _LAYOUTS[layout])  # type: ignore[no-any-return]


def encode_triangle(
    fmt: int, level: int, values: npt.ArrayLike, layout: LayoutName = "bird", strategy: StrategyName = "optimized"
) -> tuple[bytes, npt.NDArray[np.uint16], int]:
    """A base triangle (``block_count`` blocks): ``(bytes, decoded, sse)``."""
    e: _native.DispC1Encoded = _call(
        _native.dispc1_encode_triangle, int(fmt), level, _u16(values), _LAYOUTS[layout], _STRATEGIES[strategy]
    )
    return e.data, e.decoded, e.sse


@dataclasses.dataclass(frozen=True)
class CompressedMesh:
    data: bytes  # the values buffer: triangles in order, 128-byte formats at multiples of 128
    byte_offsets: npt.NDArray[np.uint32]
    block_formats: npt.NDArray[np.uint16]
    min_max: npt.NDArray[np.uint16]  # (triangles, 2), of the decoded values
    decoded: npt.NDArray[np.uint16]  # same layout and offsets as the input values
    histogram: list[tuple[int, int, int]]  # (count, level, block format), by level then format
    edge_mismatches: int  # constrained vertices that could not be reproduced (0: watertight)
    gate_failures: int  # triangles that met no quality gate and took the last format


def compress_mesh(
    indices: npt.ArrayLike,
    levels: npt.ArrayLike,
    values: npt.ArrayLike,
    *,
    value_offsets: npt.ArrayLike | None = None,
    layout: LayoutName = "bird",
    min_psnr: float = 50.0,
    max_error: int | None = None,
    formats: str | Iterable[str | int] | None = None,
    lossless_boundary: bool | Literal["even"] = False,
    threads: int = 1,
    strategy: StrategyName = "optimized",
    cancel: CancelToken | None = None,
) -> CompressedMesh:
    """Compresses a mesh's displacement watertight (see dispc1.h ``compress_mesh``).

    ``indices``: ``(T, 3)`` vertex ids (W, U, V); ``levels``: ``(T,)`` 0..5; ``values``: each
    triangle's ``vertex_count(level)`` values back to back (or at ``value_offsets``).
    ``max_error`` replaces the PSNR gate. ``lossless_boundary=True`` keeps every vertex of
    mesh-boundary edges exact; ``"even"`` only the even ones (NVIDIA's behaviour).
    ``cancel``: a :class:`~microbake.cancel.CancelToken` another thread may cancel, which makes
    the call raise :class:`~microbake.errors.Canceled` within about one triangle's encode.
    """
    idx = np.ascontiguousarray(indices, dtype=np.uint32).reshape(-1)
    lv = np.ascontiguousarray(levels, dtype=np.int64).reshape(-1)
    if lv.size and (lv.min() < 0 or lv.max() > 5):
        raise DispC1Error("DispC1 subdivision levels are 0..5")
    offsets = None if value_offsets is None else np.ascontiguousarray(value_offsets, dtype=np.uint64).reshape(-1)
    if max_error is not None and max_error < 0:
        raise DispC1Error("max_error must be >= 0")
    opts = _native.DispC1CompressOptions()
    opts.min_psnr = float(min_psnr) if max_error is None else 0.0
    opts.max_error = -1 if max_error is None else int(max_error)
    opts.formats = parse_formats(formats)
    opts.lossless_boundary = 2 if lossless_boundary == "even" else 1 if lossless_boundary else 0
    opts.threads = _threads.clamp(threads)
    opts.strategy = _STRATEGIES[strategy]
    r: _native.DispC1CompressedMesh = _call(
        _native.dispc1_compress_mesh,
        idx,
        lv.astype(np.uint8),
        _u16(values),
        offsets,
        _LAYOUTS[layout],
        opts,
        None if cancel is None else cancel._flag,
    )
    return CompressedMesh(
        data=r.data,
        byte_offsets=r.byte_offsets,
        block_formats=r.block_formats,
        min_max=r.min_max,
        decoded=r.decoded,
        histogram=list(r.histogram),
        edge_mismatches=r.edge_mismatches,
        gate_failures=r.gate_failures,
    )


def decompress_mesh(
    levels: npt.ArrayLike,
    data: bytes,
    byte_offsets: npt.ArrayLike,
    block_formats: npt.ArrayLike,
    *,
    layout: LayoutName = "bird",
    threads: int = 1,
) -> npt.NDArray[np.uint16]:
    """Every triangle's values back to back, in ``layout`` order."""
    lv = np.ascontiguousarray(levels, dtype=np.int64).reshape(-1)
    if lv.size and (lv.min() < 0 or lv.max() > 5):
        raise DispC1Error("DispC1 subdivision levels are 0..5")
    return _call(  # type: ignore[no-any-return]
        _native.dispc1_decompress_mesh,
        lv.astype(np.uint8),
        np.frombuffer(data, np.uint8),
        np.ascontiguousarray(byte_offsets, dtype=np.uint32),
        np.ascontiguousarray(block_formats, dtype=np.uint16),
        _LAYOUTS[layout],
        _threads.clamp(threads),
    )


def stats(
    reference: npt.ArrayLike,
    decoded: npt.ArrayLike,
    levels: Sequence[int] | npt.ArrayLike,
    compressed_bytes: int,
    block_formats: npt.ArrayLike,
) -> dict[str, Any]:
    """Size and quality figures of a compressed mesh, JSON-ready."""
    ref = np.asarray(reference, dtype=np.int64).reshape(-1)
    dec = np.asarray(decoded, dtype=np.int64).reshape(-1)
    lv = np.asarray(levels, dtype=np.int64).reshape(-1)
    bf = np.asarray(block_formats, dtype=np.int64).reshape(-1)
    microtris = int((4**lv).sum())
    err = dec - ref
    mse = float((err * err).mean()) if err.size else 0.0
    uncompressed = int(((2**lv + 1) * (2**lv + 2) // 2).sum()) * 2
    hist: dict[tuple[int, int], int] = {}
    for level, fmt in zip(lv.tolist(), bf.tolist(), strict=True):
        hist[(level, fmt)] = hist.get((level, fmt), 0) + 1
    return {
        "triangles": int(lv.size),
        "micro_triangles": microtris,
        "bytes": int(compressed_bytes),
        "bytes_per_micro_triangle": compressed_bytes / microtris if microtris else 0.0,
        "uncompressed_16bit_bytes": uncompressed,
        "ratio_vs_16bit": uncompressed / compressed_bytes if compressed_bytes else 0.0,
        "psnr": 10 * math.log10(2048**2 / mse) if mse > 0 else None,  # None: lossless
        "lossless": mse == 0,
        "rmse": math.sqrt(mse),
        "max_error": int(np.abs(err).max()) if err.size else 0,
        "histogram": [
            {"subdiv_level": level, "block_format": fmt, "name": BlockFormat(fmt).name.lower(), "count": count}
            for (level, fmt), count in sorted(hist.items())
        ],
    }
