"""microbake.obj: the one OBJ reader, and the two views of it (omm's UVs, dmm's topology)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from microbake import dmm, obj, omm, omm_assets
from microbake.errors import InputError, LimitExceeded


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "m.obj"
    p.write_text(text)
    return p


def test_positions_and_texcoords_per_corner(tmp_path: Path) -> None:
    p = _write(
        tmp_path,
        "# a quad, fanned; UVs per wedge (vt ids differ from v ids)\n"
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\n"
        "f 1/5 2/2/1 3/3 4/-1\n",
    )
    m = obj.read_obj(p)
    assert m.positions.tolist() == [[0, 1, 2], [0, 2, 3]] and m.positions.dtype == np.uint32
    assert m.texcoords is not None and m.texcoords.tolist() == [[4, 1, 2], [4, 2, 4]]
    assert m.uvs.tolist() == [[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]]
    idx, uv = omm_assets.read_obj(p)  # omm's view: vt ids, v flipped to glTF's
    assert idx.tolist() == m.texcoords.tolist() and uv[:, 1].tolist() == [1, 1, 0, 0, 0.5]
    assert dmm.read_obj_triangles(str(p)).tolist() == m.positions.tolist()  # dmm's view: topology


def test_topology_only_and_ids_before_their_lines(tmp_path: Path) -> None:
    m = obj.read_obj(_write(tmp_path, "f 1 2 3\nv 0 0 0\nf -1 1 5\n"))
    assert m.positions.tolist() == [[0, 1, 2], [0, 0, 4]] and m.texcoords is None and m.uvs.shape == (0, 2)
    with pytest.raises(omm.OmmError, match="no texture coordinates"):
        omm_assets.read_obj(tmp_path / "m.obj")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("v 0 0 0\n", "no faces"),
        ("vt x y\nf 1/1 1/1 1/1\n", r"m\.obj:1: a vt line needs numbers"),
        ("vt 0 0\nf 1/1 a/1 1/1\n", r"m\.obj:2: 'a/1' is not a v, v/vt or v/vt/vn index"),
        ("vt 0 0\nf 1/1 1/b 1/1\n", "'1/b' is not a v"),
        ("f -1 1 1\n", r"face index -1 in '-1' names nothing"),
        ("vt 0 0\nf 1/1 1/2 1/1\n", "texture coordinate that does not exist"),
    ],
)
def test_bad_files_name_the_line(tmp_path: Path, text: str, message: str) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(obj.ObjError, match=message):
        obj.read_obj(p)
    with pytest.raises(omm.OmmError):
        omm_assets.read_obj(p)
    assert issubclass(obj.ObjError, InputError)


def test_dmm_errors_stay_dmm_errors(tmp_path: Path) -> None:
    with pytest.raises(dmm.DmmError, match="no faces"):
        dmm.read_obj_triangles(str(_write(tmp_path, "v 1 2 3\n")))


def test_triangle_cap_while_reading(tmp_path: Path) -> None:
    p = _write(tmp_path, "vt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nf 1/1 2/2 3/3 4/4\n")  # 2 triangles
    with pytest.raises(LimitExceeded, match="more than the limit of 1 triangles"):
        obj.read_obj(p, max_triangles=1)
    assert len(obj.read_obj(p, max_triangles=2).positions) == 2 and len(obj.read_obj(p).positions) == 2
