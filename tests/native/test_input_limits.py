"""Bombs are refused before they are decoded or allocated, with a LimitExceeded naming the limit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from microbake import gltf, images, omm_assets
from microbake.errors import InputError, LimitExceeded

from ..input_assets import png_header, quad_gltf


def test_a_png_declaring_30000_squared_is_refused_from_its_header(tmp_path: Path) -> None:
    bomb = tmp_path / "bomb.png"
    bomb.write_bytes(png_header(30000, 30000))
    with pytest.raises(LimitExceeded, match=r"30000x30000 = 900000000 pixels.*max_pixels") as e:
        images.load_alpha(bomb)
    assert e.value.limit == "max_pixels" and e.value.value == images.MAX_PIXELS
    with pytest.raises(LimitExceeded):
        images.load_alpha_bytes(bomb.read_bytes(), ".png", "bomb.png", max_pixels=1 << 20)
    # an OBJ baked over it, and the same header as a glTF texture
    obj = tmp_path / "m.obj"
    obj.write_text("vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    with pytest.raises(LimitExceeded, match="max_pixels"):
        omm_assets.bake_asset(obj, texture=bomb, level=2)
    path = quad_gltf(tmp_path / "asset", image_uri="bomb.png")
    (path.parent / "bomb.png").write_bytes(bomb.read_bytes())
    with pytest.raises(LimitExceeded, match="max_pixels"):
        omm_assets.bake_asset(path, level=2, max_pixels=1 << 24)


def test_the_pixel_limit_is_a_parameter(tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")  # a 4x4 texture
    with pytest.raises(LimitExceeded, match="4x4 = 16 pixels"):
        omm_assets.bake_asset(path, level=2, max_pixels=15)
    assert omm_assets.bake_asset(path, level=2, max_pixels=16).primitives


@pytest.mark.parametrize("with_view", [True, False])
def test_an_accessor_count_of_2_31_is_refused_before_allocating(tmp_path: Path, with_view: bool) -> None:
    path = quad_gltf(tmp_path / "asset")
    js = json.loads(path.read_text())
    js["accessors"][1]["count"] = 2**31
    if not with_view:
        del js["accessors"][1]["bufferView"]
    path.write_text(json.dumps(js))
    with pytest.raises(InputError, match="accessor 1"):
        omm_assets.bake_asset(path, level=2)
    with pytest.raises(LimitExceeded, match="max_bytes"):
        gltf.load(path).accessor(1)


def test_bytes_read_are_bounded(tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")
    size = path.stat().st_size
    with pytest.raises(LimitExceeded, match="max_bytes"):
        gltf.load(path, max_bytes=size - 1)  # the document itself
    with pytest.raises(LimitExceeded, match=r"'quad\.bin'.*max_bytes"):
        gltf.load(path, max_bytes=size + 10)  # its buffer (92 bytes)
    assert gltf.load(path, max_bytes=size + 92).buffers[0]


def test_triangles_are_bounded(tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")  # 2 triangles
    with pytest.raises(LimitExceeded, match="max_triangles"):
        omm_assets.bake_asset(path, level=2, max_triangles=1)
    assert omm_assets.bake_asset(path, level=2, max_triangles=2).primitives
    obj = tmp_path / "m.obj"
    obj.write_text("vt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nf 1/1 2/2 3/3 4/4\n")
    with pytest.raises(LimitExceeded, match="max_triangles"):
        omm_assets.read_obj(obj, max_triangles=1)
