"""A glTF's uris resolve strictly inside its folder: nothing else is read or packed back."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from microbake import gltf, omm_assets
from microbake.errors import InputError

from ..input_assets import SECRET, TRAVERSALS, quad_gltf


@pytest.mark.parametrize("role", ["buffer_uri", "image_uri"])
@pytest.mark.parametrize("uri", TRAVERSALS)
def test_every_traversal_form_is_refused_naming_the_uri(tmp_path: Path, role: str, uri: str) -> None:
    path = quad_gltf(tmp_path / "asset", **{role: uri})
    with pytest.raises(InputError) as e:
        gltf.load(path)
    assert isinstance(e.value, gltf.GltfError) and repr(uri) in str(e.value)
    with pytest.raises(InputError, match="is refused"):
        omm_assets.bake_asset(path, level=2)


def test_a_symlink_inside_the_folder_is_followed(tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")
    (path.parent / "tex").mkdir()
    os.symlink("../alpha.png", path.parent / "tex" / "alias.png")
    js = json.loads(path.read_text())
    js["images"][0]["uri"] = "tex/alias.png"
    path.write_text(json.dumps(js))
    asset = omm_assets.bake_asset(path, level=2)
    assert asset.primitives[0].bake.omm_count >= 0


def test_percent_encoded_names_inside_the_folder_still_work(tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset", image_uri="my%20alpha.png")
    shutil.copy(path.parent / "alpha.png", path.parent / "my alpha.png")
    assert omm_assets.bake_asset(path, level=2).primitives


def test_an_unused_image_is_not_packed_into_the_glb(tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")
    (path.parent / "unused.png").write_bytes(SECRET)
    js = json.loads(path.read_text())
    js["images"] = [{"uri": "unused.png"}, *js["images"]]
    js["textures"][0]["source"] = 1
    path.write_text(json.dumps(js))
    asset = omm_assets.bake_asset(path, level=2)
    glb = asset.to_gltf().to_glb()
    assert SECRET not in glb
    doc = gltf.load_bytes(glb)
    assert len(doc.json["images"]) == 1 and doc.json["textures"][0]["source"] == 0
    data, _, _ = doc.image(0)
    assert data == (path.parent / "alpha.png").read_bytes()


def test_gltf_output_copies_only_files_inside_the_folder(tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")
    doc = gltf.load(path)
    doc.json["images"][0]["uri"] = "../secret.bin"  # changed after loading: save refuses it too
    with pytest.raises(gltf.GltfError, match="refused"):
        doc.save(tmp_path / "out" / "x.gltf")
    assert not any(SECRET in f.read_bytes() for f in (tmp_path / "out").rglob("*") if f.is_file())


def test_an_obj_mtllib_is_never_followed(tmp_path: Path) -> None:
    """OBJ materials are not read (the alpha texture is given on its own): an ``mtllib``
    naming a device or a file outside the folder is ignored, never opened."""
    obj = tmp_path / "m.obj"
    obj.write_text("mtllib /dev/zero\nmtllib ../../etc/passwd\nusemtl leaf\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    idx, uv = omm_assets.read_obj(obj)
    assert idx.shape == (1, 3) and uv.shape == (3, 2)
