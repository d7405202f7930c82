"""Readers for ../shared/vectors/omm (layout in its README) and state expansion helpers."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from microbake import grid, omm

ROOT = Path(__file__).resolve().parents[3] / "shared" / "vectors" / "omm"
ADDRESS = {v: k for k, v in omm.ADDRESS_MODES.items()}
FILTER = {0: "nearest", 1: "linear"}
PROMOTION = {0: "nearest", 1: "force-opaque", 2: "force-transparent"}


@dataclasses.dataclass
class Case:
    name: str
    uvs: npt.NDArray[np.float32]  # (V, 2)
    indices: npt.NDArray[np.uint32]  # (T, 3)
    alpha: npt.NDArray[np.uint8]  # (H, W)
    info: dict[str, Any]


@dataclasses.dataclass
class Run:
    name: str
    meta: dict[str, Any]
    index: npt.NDArray[np.int32]
    desc: bytes
    array: bytes

    @property
    def level(self) -> int:
        return int(self.meta["subdivision_level"])

    @property
    def state_format(self) -> int:
        return 2 if self.meta["format"] == 1 else 4


def cases() -> list[str]:
    return sorted(p.name for p in ROOT.iterdir() if (p / "inputs").is_dir())


def runs(case: str) -> list[str]:
    return sorted(p.name for p in (ROOT / case).iterdir() if (p / "meta.json").is_file())


def load_case(name: str) -> Case:
    d = ROOT / name / "inputs"
    info = json.loads((d / "case.json").read_text())
    w, h = info["texture_width"], info["texture_height"]
    return Case(
        name,
        np.fromfile(d / "uv.f32", np.float32).reshape(-1, 2),
        np.fromfile(d / "indices.u32", np.uint32).reshape(-1, 3),
        np.fromfile(d / "texture.u8", np.uint8).reshape(h, w),
        info,
    )


def load_run(case: str, name: str) -> Run:
    d = ROOT / case / name
    return Run(
        name,
        json.loads((d / "meta.json").read_text()),
        np.fromfile(d / "index.i32", np.int32),
        (d / "desc.bin").read_bytes(),
        (d / "array.bin").read_bytes(),
    )


def expand(index: npt.NDArray[np.int32], desc: bytes, array: bytes, level: int) -> npt.NDArray[np.uint8]:
    """(T, 4^level) states, special indices expanded."""
    d = np.frombuffer(desc, omm.DESCRIPTOR_DTYPE)
    out = np.empty((len(index), 4**level), np.uint8)
    decoded: dict[int, npt.NDArray[np.uint8]] = {}
    for t, x in enumerate(index.tolist()):
        if x < 0:
            out[t] = -x - 1
            continue
        if x not in decoded:
            rec = d[x]
            assert int(rec["subdivision_level"]) == level
            decoded[x] = omm.decode_block(array, int(rec["offset"]), level, int(rec["format"]))
        out[t] = decoded[x]
    return out


def micro_uvs(uvs: npt.NDArray[np.float32], tri: npt.NDArray[np.uint32], level: int) -> npt.NDArray[np.float64]:
    """(len(tri), 4^level, 3, 2) UVs of every micro-triangle, from the bird-curve corners."""
    n = 1 << level
    tab = grid.bird_triangles_table(level).reshape(-1, 7).astype(np.float64)
    p = uvs.astype(np.float64)[tri]  # (K, 3, 2)
    out = np.empty((len(tri), len(tab), 3, 2))
    for c in range(3):
        u, v = tab[:, 2 * c], tab[:, 2 * c + 1]
        w = n - u - v
        out[:, :, c, :] = (
            w[None, :, None] * p[:, None, 0] + u[None, :, None] * p[:, None, 1] + v[None, :, None] * p[:, None, 2]
        ) / n
    return out
