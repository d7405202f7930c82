"""The one Wavefront OBJ reader: ``v``, ``vt`` and ``f`` lines, per face corner the position
id and (when given) the texture-coordinate id, faces with more corners fanned.

Hand-written rather than through pymeshlab (280 MB installed): MeshLab's importer follows
``mtllib`` and the texture files it names (a server reads only the files a job sent), has
no triangle cap before it allocates, and silently drops faces naming positions the file
does not hold, which a displacement mesh's topology (position ids only) may do.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import numpy.typing as npt

from microbake.errors import InputError, LimitExceeded

__all__ = ["ObjError", "ObjMesh", "read_obj"]


class ObjError(InputError):
    """The OBJ file cannot be read; the message names the file and line."""


@dataclasses.dataclass(frozen=True)
class ObjMesh:
    positions: npt.NDArray[np.uint32]  # (T, 3) 0-based position ids per triangle corner
    texcoords: npt.NDArray[np.uint32] | None  # (T, 3) 0-based vt ids; None when a corner has none
    uvs: npt.NDArray[np.float32]  # (N, 2) the vt lines as written (v = 0 is the bottom row)


def read_obj(path: str | os.PathLike[str], *, max_triangles: int | None = None) -> ObjMesh:
    """Reads the faces of an OBJ file. A negative id counts back from the ``v`` / ``vt`` lines
    read so far; a positive position id may come before (or without) its ``v`` line. More than
    ``max_triangles`` triangles: :class:`~microbake.errors.LimitExceeded`, raised while reading."""
    vts: list[tuple[float, float]] = []
    positions: list[tuple[int, int, int]] = []
    texcoords: list[tuple[int, int, int]] = []
    has_uv = True
    count = 0
    with open(path, encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                count += 1
            elif parts[0] == "vt":
                try:
                    vts.append((float(parts[1]), float(parts[2]) if len(parts) > 2 else 0.0))
                except (IndexError, ValueError):
                    raise ObjError(f"{path}:{lineno}: a vt line needs numbers") from None
            elif parts[0] == "f":
                pos, tex = [], []
                for corner in parts[1:]:
                    fields = corner.split("/")
                    pos.append(_index(fields[0], count, path, lineno, corner))
                    if len(fields) < 2 or not fields[1]:
                        has_uv = False
                        tex.append(0)
                    else:
                        tex.append(_index(fields[1], len(vts), path, lineno, corner))
                for k in range(1, len(pos) - 1):  # fan
                    positions.append((pos[0], pos[k], pos[k + 1]))
                    texcoords.append((tex[0], tex[k], tex[k + 1]))
                if max_triangles is not None and len(positions) > max_triangles:
                    raise LimitExceeded(
                        f"{path}: more than the limit of {max_triangles} triangles (max_triangles)",
                        "max_triangles",
                        max_triangles,
                    )
    if not positions:
        raise ObjError(f"{path}: no faces")
    uv = np.array(vts, np.float32).reshape(-1, 2)
    tris = np.array(texcoords, np.int64)
    if has_uv and tris.max() >= len(uv):
        raise ObjError(f"{path}: a face refers to a texture coordinate that does not exist")
    return ObjMesh(np.array(positions, np.uint32), tris.astype(np.uint32) if has_uv else None, uv)


def _index(token: str, count: int, path: str | os.PathLike[str], lineno: int, corner: str) -> int:
    """A 1-based (or negative, relative) OBJ id as a 0-based one."""
    try:
        i = int(token)
    except ValueError:
        raise ObjError(f"{path}:{lineno}: {corner!r} is not a v, v/vt or v/vt/vn index") from None
    out = i - 1 if i > 0 else count + i
    if not 0 <= out < 2**32:
        raise ObjError(f"{path}:{lineno}: face index {i} in {corner!r} names nothing")
    return out
