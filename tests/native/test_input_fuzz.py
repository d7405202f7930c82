"""The readers on mutated real assets (byte flips, truncations, JSON field mutations of the
shared glTFs, OBJs and PNG): they succeed or raise an InputError, nothing else escapes."""

from __future__ import annotations

import contextlib
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from microbake import dmm, gltf, images, omm_assets
from microbake.errors import InputError

SHARED = Path(__file__).resolve().parents[3] / "shared" / "assets"
GLTFS = [
    SHARED / "omm" / "GlassVaseFlowers" / "glTF" / "GlassVaseFlowers.gltf",
    SHARED / "omm" / "AlphaBlendModeTest" / "glTF" / "AlphaBlendModeTest.gltf",
]
OBJS = [*sorted((SHARED / "bad").glob("*/*.obj")), SHARED / "dmm" / "spot" / "spot_control_mesh.obj"]
FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# values a hostile (or broken) exporter writes where a reader expects something else
ODD = st.sampled_from([-1, 0, 1, 2**31, 2**64, 0.5, 1e308, float("nan"), "x", "", None, True, [], [1], {}, {"a": 1}])


@pytest.fixture(scope="module")
def copies(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """The shared glTF folders copied (their uris resolve inside the copy)."""
    out = []
    for g in GLTFS:
        d = tmp_path_factory.mktemp(g.stem)
        shutil.copytree(g.parent, d, dirs_exist_ok=True)
        out.append(d / g.name)
    return out


def _bake(path: Path) -> None:
    with contextlib.suppress(InputError):
        omm_assets.bake_asset(path, level=1, include_blend=True)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list) and len(node) <= 16:  # not every float of a long array
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


@FUZZ
@given(which=st.integers(0, 1), pick=st.integers(0, 10**9), value=ODD, delete=st.booleans())
def test_json_field_mutations_of_real_gltfs(
    copies: list[Path], which: int, pick: int, value: Any, delete: bool
) -> None:
    src = copies[which]
    js = json.loads(src.read_text())
    paths = [p for p in _paths(js) if p[0] != "asset"]
    path = paths[pick % len(paths)]
    node = js
    for k in path[:-1]:
        node = node[k]
    if delete and isinstance(node, dict):
        del node[path[-1]]
    else:
        node[path[-1]] = value
    mutated = src.with_name("mutated.gltf")
    mutated.write_text(json.dumps(js))
    _bake(mutated)
    with contextlib.suppress(InputError):
        dmm.read_mesh_triangles(str(mutated))


@FUZZ
@given(data=st.data())
def test_byte_flips_and_truncations_of_gltf_and_glb(copies: list[Path], data: st.DataObject) -> None:
    src = copies[data.draw(st.integers(0, 1))]
    raw = bytearray(src.read_bytes())
    if data.draw(st.booleans()):
        glb = src.with_name("whole.glb")
        if not glb.exists():
            glb.write_bytes(gltf.load(src).to_glb())
        raw = bytearray(glb.read_bytes())
    for _ in range(data.draw(st.integers(1, 8))):
        at = data.draw(st.integers(0, len(raw) - 1))
        raw[at] ^= 1 << data.draw(st.integers(0, 7))
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    mutated = src.with_name("mutated" + (".glb" if raw[:4] == b"glTF" else ".gltf"))
    mutated.write_bytes(bytes(raw))
    _bake(mutated)


@FUZZ
@given(data=st.data())
def test_byte_flips_and_truncations_of_a_png(data: st.DataObject) -> None:
    png = (SHARED / "omm" / "GlassVaseFlowers" / "glTF" / "shrub_sorrel_01_color_1k.png").read_bytes()
    raw = bytearray(png[: data.draw(st.integers(8, 4096))]) if data.draw(st.booleans()) else bytearray(png)
    for _ in range(data.draw(st.integers(0, 8))):
        at = data.draw(st.integers(0, min(len(raw) - 1, 4096)))  # the header and first chunks
        raw[at] ^= 1 << data.draw(st.integers(0, 7))
    try:
        a = images.load_alpha_bytes(bytes(raw), ".png", "leaf.png")
    except InputError:
        return
    assert a.alpha.dtype == np.float32 and a.alpha.ndim == 2


@FUZZ
@given(data=st.data())
def test_byte_flips_and_truncations_of_objs(tmp_path_factory: pytest.TempPathFactory, data: st.DataObject) -> None:
    raw = bytearray(OBJS[data.draw(st.integers(0, len(OBJS) - 1))].read_bytes())
    for _ in range(data.draw(st.integers(0, 16))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.sampled_from(b"0123456789-/ .\nfvt#x"))
    if data.draw(st.booleans()):
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    path = tmp_path_factory.getbasetemp() / "mutated.obj"
    path.write_bytes(bytes(raw))
    for read in (omm_assets.read_obj, dmm.read_obj_triangles):
        with contextlib.suppress(InputError):
            read(str(path))


@pytest.mark.parametrize(
    ("where", "value", "message"),
    [
        (("meshes", 0, "primitives", 0, "material"), 7, "material 7 names no material"),
        (("materials", 0, "pbrMetallicRoughness", "baseColorTexture", "index"), 9, "index 9 names no texture"),
        (("textures", 0, "sampler"), 3, "sampler 3 names no sampler"),
        (("textures", 0, "source"), 4, "source 4 names no image"),
        (("meshes", 0, "primitives", 0, "attributes", "TEXCOORD_0"), 99, "TEXCOORD_0 99 names no accessor"),
        (("meshes", 0, "primitives", 0, "indices"), 1, "accessor 1 is VEC2, SCALAR is needed"),
        (("accessors", 0, "componentType"), 1234, "componentType 1234"),
        (("bufferViews", 0, "buffer"), 2, "buffer 2 names no buffer"),
    ],
)
def test_a_dangling_index_is_an_input_error_naming_it(tmp_path: Path, where: tuple, value: Any, message: str) -> None:
    from ..input_assets import quad_gltf

    path = quad_gltf(tmp_path / "asset")
    js = json.loads(path.read_text())
    node = js
    for k in where[:-1]:
        node = node[k]
    node[where[-1]] = value
    path.write_text(json.dumps(js))
    with pytest.raises(InputError, match=message):
        omm_assets.bake_asset(path, level=2)
