"""Baking from asset files: glTF/GLB in and out, OBJ + texture, materials and samplers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from microbake import bary, gltf, images, omm, omm_assets

from .gltf_check import check, check_glb_container
from .omm_vectors import expand, load_case, load_run

ASSETS = Path(__file__).resolve().parents[3] / "shared" / "assets" / "omm"
GVF = ASSETS / "GlassVaseFlowers" / "glTF" / "GlassVaseFlowers.gltf"
ABM = ASSETS / "AlphaBlendModeTest" / "glTF" / "AlphaBlendModeTest.gltf"


def _states(b: omm.Bake) -> list[np.ndarray]:
    return [b.states(t) for t in range(len(b.indices))]


def test_glass_vase_flowers_to_glb_matches_the_bary(tmp_path):
    asset = omm_assets.bake_asset(GVF, level=5)
    assert [p.material for p in asset.primitives] == ["Flowers"]
    assert any("BLEND is not baked" in w for w in asset.warnings)
    asset.write(tmp_path / "out.glb")
    asset.write(tmp_path / "out.bary")
    data = (tmp_path / "out.glb").read_bytes()
    check_glb_container(data)
    doc = gltf.load(tmp_path / "out.glb")
    (prim,) = check(doc)
    # the input is preserved: every original accessor reads the same
    src = gltf.load(GVF)
    for i in range(len(src.json["accessors"])):
        assert np.array_equal(src.accessor(i), doc.accessor(i))
    assert doc.json["images"][0]["mimeType"] in ("image/png", "image/jpeg") and "uri" not in doc.json["images"][0]
    # the .bary holds the same states
    f = bary.from_bytes((tmp_path / "out.bary").read_bytes(), strict=True)
    mapping, tris, values = f.array("MeshTriangleMappings"), f.triangles, f.values.tobytes()
    for t, (kind, s) in enumerate(prim["states"]):
        m = int(mapping[t])
        if kind == "special":
            assert m == -s - 1
        else:
            r = tris[m]
            got = omm.decode_block(values, int(r["values_offset"]), int(r["subdiv_level"]), int(r["block_format"]))
            assert np.array_equal(got, s)


def test_gltf_output_keeps_external_files(tmp_path):
    asset = omm_assets.bake_asset(GVF, level=3)
    written = asset.write(tmp_path / "sub" / "flowers.gltf")
    names = {p.name for p in written}
    assert {"flowers.gltf", "flowers.bin", "GlassVaseFlowers.bin", "shrub_sorrel_01_color_1k.png"} <= names
    doc = gltf.load(tmp_path / "sub" / "flowers.gltf")
    check(doc)
    assert json.loads((tmp_path / "sub" / "flowers.gltf").read_text())["asset"]


def test_gvf_bake_from_the_gltf_equals_the_vector_inputs():
    """The glTF path (texture through OpenImageIO, UVs from the accessor) sees the vector's inputs."""
    case, run = load_case("GlassVaseFlowers"), load_run("GlassVaseFlowers", "oc4_L4")
    asset = omm_assets.bake_asset(GVF, level=4, compare="gt")
    (p,) = asset.primitives
    assert np.array_equal(p.uvs, case.uvs) and np.array_equal(p.indices, case.indices)
    direct = omm.bake(case.indices, case.uvs, case.alpha, level=4)
    assert p.bake.array == direct.array and np.array_equal(p.bake.indices, direct.indices)
    ours = expand(p.bake.indices, p.bake.descriptor_bytes(), p.bake.array, 4)
    ref = expand(run.index, run.desc, run.array, 4)
    assert ((ours < 2) & (ref < 2) & (ours != ref)).sum() == 0


def test_alpha_blend_mode_test_honours_its_three_cutoffs():
    asset = omm_assets.bake_asset(ABM, level=6)
    by_cut = {p.cutoff: p for p in asset.primitives}
    assert set(by_cut) == {0.25, 0.5, 0.75} and all(p.compare == "ge" for p in asset.primitives)
    for cut, name in (
        (0.25, "AlphaBlendModeTest_mask_cut0.25"),
        (0.5, "AlphaBlendModeTest"),
        (0.75, "AlphaBlendModeTest_mask_cut0.75"),
    ):
        case, run = load_case(name), load_run(name, "oc4_L6")
        b = by_cut[cut].bake
        assert np.array_equal(by_cut[cut].uvs, case.uvs)
        ours = expand(b.indices, b.descriptor_bytes(), b.array, 6)
        ref = expand(run.index, run.desc, run.array, 6)
        assert ((ours < 2) & (ref < 2) & (ours != ref)).sum() == 0
        assert (ours < 2).mean() >= (ref < 2).mean() - 1e-4
    # more opaque at a lower cutoff
    known_o = {c: by_cut[c].bake.state_counts[1] for c in by_cut}
    assert known_o[0.25] > known_o[0.5] > known_o[0.75]
    blend = omm_assets.bake_asset(ABM, level=4, include_blend=True)
    assert sum(p.alpha_mode == "BLEND" for p in blend.primitives) == 2


def _write_quad_gltf(tmp_path: Path, *, alpha: np.ndarray, material: dict, sampler: dict, uvs: np.ndarray) -> Path:
    rgba = np.zeros((*alpha.shape, 4), np.uint8)
    rgba[..., 3] = alpha
    images.save_png(tmp_path / "a.png", rgba)
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    blob = idx.tobytes() + bytes(4) + pos.tobytes() + uvs.astype(np.float32).tobytes()
    (tmp_path / "q.bin").write_bytes(blob)
    js = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "q.bin", "byteLength": len(blob)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 12},
            {"buffer": 0, "byteOffset": 16, "byteLength": 48},
            {"buffer": 0, "byteOffset": 64, "byteLength": 32},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5123, "count": 6, "type": "SCALAR"},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
        ],
        "images": [{"uri": "a.png"}],
        "samplers": [sampler],
        "textures": [{"source": 0, "sampler": 0}],
        "materials": [material],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 1, "TEXCOORD_0": 2}, "indices": 0, "material": 0}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }
    (tmp_path / "q.gltf").write_text(json.dumps(js))
    return tmp_path / "q.gltf"


def test_material_factor_transform_and_sampler_are_applied(tmp_path):
    rng = np.random.default_rng(7)
    alpha = (rng.random((16, 16)) * 255).astype(np.uint8)
    uvs = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    tt = {"offset": [0.1, -0.2], "scale": [2.0, 0.5], "rotation": 0.3}
    mat = {
        "alphaMode": "MASK",
        "alphaCutoff": 0.3,
        "pbrMetallicRoughness": {
            "baseColorFactor": [1, 1, 1, 0.8],
            "baseColorTexture": {"index": 0, "extensions": {"KHR_texture_transform": tt}},
        },
    }
    path = _write_quad_gltf(
        tmp_path, alpha=alpha, material=mat, sampler={"wrapS": 33648, "wrapT": 33071, "magFilter": 9728}, uvs=uvs
    )
    (p,) = omm_assets.bake_asset(path, level=3).primitives
    c, s = np.cos(0.3), np.sin(0.3)
    u, v = uvs[:, 0] * 2.0, uvs[:, 1] * 0.5
    want_uv = np.stack([c * u + s * v + 0.1, -s * u + c * v - 0.2], axis=1).astype(np.float32)
    assert np.allclose(p.uvs, want_uv)
    direct = omm.bake(
        np.array([[0, 1, 2], [0, 2, 3]]),
        want_uv,
        (alpha.astype(np.float32) / 255) * np.float32(0.8),
        level=3,
        cutoff=0.3,
        compare="ge",
        filter="nearest",
        address=("mirror", "clamp"),
    )
    assert p.bake.array == direct.array and np.array_equal(p.bake.indices, direct.indices)


def test_mask_texture_without_alpha_warns(tmp_path):
    rgb = np.full((8, 8, 3), 200, np.uint8)
    path = _write_quad_gltf(
        tmp_path,
        alpha=np.zeros((8, 8), np.uint8),
        material={"alphaMode": "MASK", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}},
        sampler={},
        uvs=np.array([[0, 0], [1, 0], [1, 1], [0, 1]]),
    )
    images.save_png(tmp_path / "a.png", np.dstack([rgb, np.full((8, 8), 255, np.uint8)])[..., :4])
    # an RGB JPEG has no alpha channel
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(tmp_path / "a.jpg"))
    out.open(str(tmp_path / "a.jpg"), oiio.ImageSpec(8, 8, 3, oiio.UINT8))
    out.write_image(rgb)
    out.close()
    js = json.loads(path.read_text())
    js["images"][0]["uri"] = "a.jpg"
    path.write_text(json.dumps(js))
    asset = omm_assets.bake_asset(path, level=2)
    assert any("has no alpha channel" in w for w in asset.warnings)
    assert np.all(asset.primitives[0].bake.indices == -2)  # fully opaque


def test_obj_with_texture_flips_v(tmp_path):
    case = load_case("GlassVaseFlowers")
    lines = [f"vt {u:.9g} {1 - v:.9g}" for u, v in case.uvs.astype(np.float64)]
    lines += ["v 0 0 0"] + [f"f 1/{a + 1} 1/{b + 1} 1/{c + 1}" for a, b, c in case.indices]
    (tmp_path / "m.obj").write_text("\n".join(lines) + "\n")
    asset = omm_assets.bake_asset(
        tmp_path / "m.obj", texture=ASSETS / "GlassVaseFlowers" / "glTF" / "shrub_sorrel_01_color_1k.png", level=4
    )
    (p,) = asset.primitives
    assert np.abs(p.uvs - case.uvs).max() < 1e-6
    direct = omm.bake(case.indices, p.uvs, case.alpha, level=4)
    assert p.bake.array == direct.array
    with pytest.raises(omm.OmmError, match="needs --texture"):
        omm_assets.bake_asset(tmp_path / "m.obj")
    (tmp_path / "nouv.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(omm.OmmError, match="no texture coordinates"):
        omm_assets.bake_asset(tmp_path / "nouv.obj", texture=tmp_path / "x.png")


def _tie_png(tmp_path: Path) -> Path:
    """The 4 x 4 alpha of the exact-tie case (tests/native/test_omm_properties.py) as an RGBA PNG."""
    alpha = np.array([[255, 231, 25, 0], [255, 231, 25, 0], [255, 224, 30, 0], [255, 224, 30, 0]], np.uint8)
    rgba = np.zeros((4, 4, 4), np.uint8)
    rgba[..., 3] = alpha
    images.save_png(tmp_path / "tie.png", rgba)
    return tmp_path / "tie.png"


def test_8_bit_textures_compare_exactly_at_ties(tmp_path):
    # UVs (0.5, 0.5), (0.25, 0.5), (0.25, 0.75): the alpha is 0.5 exactly at the first corner
    png = _tie_png(tmp_path)
    assert np.array_equal(images.load_alpha(png).alpha_u8[:, 1], [231, 231, 224, 224])
    (tmp_path / "t.obj").write_text("vt 0.5 0.5\nvt 0.25 0.5\nvt 0.25 0.25\nv 0 0 0\nf 1/1 1/2 1/3\n")
    for compare, want in (("gt", -4), ("ge", -2)):
        asset = omm_assets.bake_asset(tmp_path / "t.obj", texture=png, level=0, compare=compare, address="clamp")
        assert asset.primitives[0].bake.indices.tolist() == [want], compare


def test_unreadable_texture(tmp_path):
    (tmp_path / "bad.png").write_bytes(b"not a png")
    (tmp_path / "m.obj").write_text("vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 1/2 1/3\n")
    with pytest.raises(images.ImageError, match="cannot read texture"):
        omm_assets.bake_asset(tmp_path / "m.obj", texture=tmp_path / "bad.png")


def test_preview_shows_the_states():
    asset = omm_assets.bake_asset(GVF, level=4)
    img = omm_assets.render_preview(asset, size=256)
    assert img.shape == (256, 256, 4)
    colours = {tuple(c) for c in img.reshape(-1, 4)[img.reshape(-1, 4)[:, 3] > 0]}
    assert {(20, 20, 20, 255), (240, 240, 240, 255), (40, 130, 235, 255)} <= colours


@pytest.mark.parametrize("suffix", [".png", ".tga", ".tif", ".exr"])
def test_textures_load_through_openimageio(tmp_path, suffix):
    import OpenImageIO as oiio

    rng = np.random.default_rng(3)
    a8 = (rng.random((8, 12)) * 255).astype(np.uint8)
    rgba = np.dstack([np.zeros((8, 12, 3), np.uint8), a8])
    path = tmp_path / f"t{suffix}"
    if suffix == ".exr":
        px = rgba.astype(np.float32) / 255
        fmt = oiio.FLOAT
    else:
        px, fmt = rgba, oiio.UINT8
    spec = oiio.ImageSpec(12, 8, 4, fmt)
    spec.alpha_channel = 3
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(px)
    out.close()
    got = images.load_alpha(path)
    assert got.has_alpha and got.alpha.shape == (8, 12)
    want = a8.astype(np.float32) / np.float32(255)
    if suffix == ".exr":
        assert np.allclose(got.alpha, want, atol=1e-3)  # half floats
    else:
        assert np.array_equal(got.alpha, want)


ABM = ASSETS / "AlphaBlendModeTest" / "glTF" / "AlphaBlendModeTest.gltf"


def test_every_triangle_uniform_gives_no_bary_and_a_valid_glb(tmp_path):
    asset = omm_assets.bake_asset(ABM, level=0)  # level 0: every block is a special index
    assert len(asset.primitives) == 3 and not asset.has_omms
    with pytest.raises(omm.OmmError, match="nothing to store: every triangle is uniform"):
        asset.to_bary()
    with pytest.raises(omm.OmmError, match="nothing to store: every triangle is uniform"):
        asset.write(tmp_path / "x.bary")
    assert list(tmp_path.iterdir()) == []  # nothing written, no temporary file
    asset.write(tmp_path / "x.glb")
    doc = gltf.load(tmp_path / "x.glb")
    decoded = check(doc)
    assert [s for p in decoded for s in p["states"]] == [("special", 3)] * 6  # UO, every triangle
    (placeholder,) = doc.json["extensions"][omm_assets.EXTENSION]["micromaps"]  # one, shared
    assert placeholder["usageCounts"] == [1] and placeholder["usageLevels"] == [0]


def test_a_uniform_primitive_names_another_primitives_micromap(tmp_path):
    asset = omm_assets.bake_asset(GVF, level=2, include_blend=True)
    flowers, glass = asset.primitives
    assert flowers.bake.omm_count > 0 and glass.bake.omm_count == 0 and np.all(glass.bake.indices == -1)
    asset.write(tmp_path / "x.glb")
    doc = gltf.load(tmp_path / "x.glb")
    decoded = check(doc)
    assert len(doc.json["extensions"][omm_assets.EXTENSION]["micromaps"]) == 1
    ext = [
        doc.json["meshes"][p.mesh]["primitives"][p.primitive]["extensions"][omm_assets.EXTENSION]
        for p in (flowers, glass)
    ]
    assert ext[0]["micromap"] == ext[1]["micromap"] == 0
    assert decoded[1]["states"] == [("special", 0)] * len(glass.bake.indices)
    data = asset.to_bary()  # the flowers have OMMs: the .bary is written, and valid
    assert not bary.validate(data)
