"""Readers for ../shared/vectors/dispc1 (formats in its README)."""

from __future__ import annotations

import dataclasses
import struct
from pathlib import Path

import numpy as np
import numpy.typing as npt


@dataclasses.dataclass
class BlockRecord:
    tag: int
    block: bytes
    decoded: npt.NDArray[np.uint16]  # u-major
    input: npt.NDArray[np.uint16] | None = None  # u-major (encoder vectors)


@dataclasses.dataclass
class BlockFile:
    format: int
    level: int
    records: list[BlockRecord]


def read_blocks(path: Path) -> BlockFile:
    d = path.read_bytes()
    magic, version, kind = struct.unpack_from("<4sII", d, 0)
    assert magic == b"DMMV" and version == 1 and kind in (1, 2), path
    fmt, level, v, b, r = struct.unpack_from("<5I", d, 12)
    o, records = 32, []
    for _ in range(r):
        (tag,) = struct.unpack_from("<I", d, o)
        o += 4
        inp = None
        if kind == 1:
            inp = np.frombuffer(d, "<u2", v, o).copy()
            o += 2 * v
        block = d[o : o + b]
        o += b
        dec = np.frombuffer(d, "<u2", v, o).copy()
        o += 2 * v
        records.append(BlockRecord(tag, block, dec, inp))
    assert o == len(d)
    return BlockFile(fmt, level, records)


@dataclasses.dataclass
class MeshVector:
    indices: npt.NDArray[np.uint32]  # (T, 3)
    grid: npt.NDArray[np.uint32]  # (NV, 2)
    levels: npt.NDArray[np.uint16]
    value_offsets: npt.NDArray[np.uint32]
    values: npt.NDArray[np.uint16]
    min_psnr: float
    format_bits: int
    lossless_edges: int
    compressed: bytes
    byte_offsets: npt.NDArray[np.uint32]
    block_formats: npt.NDArray[np.uint16]
    min_max: npt.NDArray[np.uint16]  # (T, 2)
    decoded: npt.NDArray[np.uint16]


def read_mesh(path: Path) -> MeshVector:
    d = path.read_bytes()
    assert struct.unpack_from("<4sII", d, 0) == (b"DMMV", 1, 3)
    o = 12
    nv, t = struct.unpack_from("<II", d, o)
    o += 8

    def take(dtype: str, n: int) -> npt.NDArray[np.generic]:
        nonlocal o
        a = np.frombuffer(d, dtype, n, o).copy()
        o += a.nbytes
        return a

    indices = take("<u4", 3 * t).reshape(-1, 3)
    grid = take("<u4", 2 * nv).reshape(-1, 2)
    levels = take("<u2", t)
    offsets = take("<u4", t)
    (n,) = struct.unpack_from("<I", d, o)
    o += 4
    values = take("<u2", n)
    psnr, bits, lossless = struct.unpack_from("<fII", d, o)
    o += 12
    (c,) = struct.unpack_from("<I", d, o)
    o += 4
    compressed = d[o : o + c]
    o += c
    byte_offsets = take("<u4", t)
    formats = take("<u2", t)
    min_max = take("<u2", 2 * t).reshape(-1, 2)
    decoded = take("<u2", n)
    assert o == len(d)
    return MeshVector(
        indices,
        grid,
        levels,
        offsets,
        values,
        psnr,
        bits,
        lossless,
        compressed,
        byte_offsets,
        formats,
        min_max,
        decoded,
    )  # type: ignore[arg-type]
