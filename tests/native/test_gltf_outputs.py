"""Every glTF/GLB the library writes passes Khronos glTF-Validator with 0 errors and the
structural self-check (gltf.check); broken files fail both."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from microbake import gltf, omm_assets

from .. import gltf_validator

ASSETS = Path(__file__).resolve().parents[3] / "shared" / "assets" / "omm"
GVF = ASSETS / "GlassVaseFlowers" / "glTF" / "GlassVaseFlowers.gltf"
ABM = ASSETS / "AlphaBlendModeTest" / "glTF" / "AlphaBlendModeTest.gltf"

# (asset, bake arguments): a bake with OMMs, two primitives one of which is uniform (it names
# the other's micromap), every triangle uniform (the shared placeholder), several micromaps
CASES = {
    "gvf_l5": (GVF, {"level": 5}),
    "gvf_blend_l2": (GVF, {"level": 2, "include_blend": True}),
    "gvf_auto_2state": (GVF, {"auto": True, "max_level": 6, "format": 2}),
    "abm_l0": (ABM, {"level": 0}),
    "abm_l4": (ABM, {"level": 4}),
}


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Every kind of file the library writes: the OMM outputs as .glb and .gltf, and a plain
    document saved both ways (Document.save / to_glb without the extension)."""
    root = tmp_path_factory.mktemp("outputs")
    files: dict[str, Path] = {}
    for name, (src, kw) in CASES.items():
        asset = omm_assets.bake_asset(src, **kw)
        for suffix in (".glb", ".gltf"):
            path = root / f"{name}{suffix[1:]}" / f"{name}{suffix}"
            asset.write(path)
            files[f"{name}{suffix}"] = path
    for src, name in ((GVF, "gvf"), (ABM, "abm")):
        doc = gltf.load(src)
        for suffix in (".glb", ".gltf"):
            path = root / f"plain_{name}{suffix[1:]}" / f"{name}{suffix}"
            doc.save(path)
            files[f"plain_{name}{suffix}"] = path
    return files


def test_every_output_has_no_glTF_Validator_error(written: dict[str, Path]) -> None:
    reports = gltf_validator.assert_valid(*written.values())
    for name, rep in zip(written, reports, strict=True):
        assert rep["issues"]["numErrors"] == 0, name
        if not name.startswith("plain_"):  # the extension is there (unknown to the validator: not an error)
            assert "EXT_mesh_opacity_micromap" in rep["info"].get("extensionsUsed", []), name


def test_every_output_passes_the_self_check(written: dict[str, Path]) -> None:
    for name, path in written.items():
        report = gltf.check(path.read_bytes(), base=path.parent)
        assert report["valid"], (name, report["problems"])
        assert report["problems"] == []
        if name.startswith("plain_"):
            assert report["extension"] is None and report["micromaps"] == 0
        else:
            asset, kw = CASES[name.rsplit(".", 1)[0]]
            assert report["extension"] == gltf.OMM_EXTENSION and report["micromaps"] >= 1
            assert report["primitives"] == (2 if kw.get("include_blend") else 3 if asset == ABM else 1)


# ---- broken files: both checks see them ---------------------------------------------------
def _glb_parts(data: bytes) -> tuple[dict, bytes]:
    jlen = struct.unpack_from("<I", data, 12)[0]
    js = json.loads(data[20 : 20 + jlen])
    return js, data[20 + jlen + 8 :]


def _glb(js: dict, bin_: bytes) -> bytes:
    j = json.dumps(js, separators=(",", ":")).encode()
    j += b" " * (-len(j) % 4)
    bin_ += bytes(-len(bin_) % 4)
    total = 12 + 8 + len(j) + 8 + len(bin_)
    return (
        struct.pack("<III", 0x46546C67, 2, total)
        + struct.pack("<II", len(j), 0x4E4F534A)
        + j
        + struct.pack("<II", len(bin_), 0x004E4942)
        + bin_
    )


@pytest.fixture(scope="module")
def glb() -> bytes:
    return omm_assets.bake_asset(GVF, level=4, include_blend=True).to_gltf().to_glb()


def _ext(js: dict) -> dict:
    return js["extensions"][gltf.OMM_EXTENSION]


def _prim_ext(js: dict) -> dict:
    return js["meshes"][0]["primitives"][0]["extensions"][gltf.OMM_EXTENSION]


def _records(js: dict, bin_: bytes) -> tuple[int, int]:
    """(byte offset in the BIN chunk, count) of the first micromap's 8-byte records."""
    v = js["bufferViews"][_ext(js)["micromaps"][0]["triangles"]]
    return v.get("byteOffset", 0), v["byteLength"] // 8


def _set_record(js: dict, bin_: bytes, i: int, offset: int | None = None, level: int | None = None) -> bytes:
    start, _ = _records(js, bin_)
    b = bytearray(bin_)
    o, lv, f = struct.unpack_from("<IHH", b, start + 8 * i)
    struct.pack_into("<IHH", b, start + 8 * i, o if offset is None else offset, lv if level is None else level, f)
    return bytes(b)


def _corrupt(name: str, data: bytes) -> bytes:
    js, bin_ = _glb_parts(data)
    if name == "truncated":
        return data[: len(data) // 2]
    if name == "bad_magic":
        return b"glTX" + data[4:]
    if name == "length_field":
        return data[:8] + struct.pack("<I", len(data) + 4) + data[12:]
    if name == "view_past_buffer":
        js["bufferViews"][0]["byteLength"] = js["buffers"][0]["byteLength"] + 64
    elif name == "accessor_past_view":
        a = js["accessors"][_prim_ext(js)["micromapIndices"]]
        a["count"] = a["count"] * 4
    elif name == "index_out_of_range":
        prim = js["meshes"][0]["primitives"][0]
        pos = js["accessors"][prim["attributes"]["POSITION"]]
        pos["count"] = 3  # indices now name vertices past the count
        for key in ("min", "max"):
            pos.pop(key, None)
        for attr in prim["attributes"].values():
            js["accessors"][attr]["count"] = 3
            for key in ("min", "max"):
                js["accessors"][attr].pop(key, None)
    elif name == "unresolved_micromap":
        _prim_ext(js)["micromap"] = 7
    elif name == "missing_bufferview":
        js["accessors"][0]["bufferView"] = len(js["bufferViews"]) + 3
    else:
        raise AssertionError(name)
    return _glb(js, bin_)


CORRUPTIONS = {  # name -> a code the self-check reports
    "truncated": "GLB_HEADER",
    "bad_magic": "JSON",  # no longer a GLB: read as JSON, which it is not
    "length_field": "GLB_HEADER",
    "view_past_buffer": "BUFFER_VIEW_TOO_LONG",
    "accessor_past_view": "ACCESSOR_TOO_LONG",
    "index_out_of_range": "ACCESSOR_INDEX_OOB",
    "unresolved_micromap": "UNRESOLVED_REFERENCE",
    "missing_bufferview": "UNRESOLVED_REFERENCE",
}


def test_broken_files_get_glTF_Validator_errors(glb: bytes, tmp_path: Path) -> None:
    """The harness can fail: the validator finds errors in core-glTF corruptions."""
    paths = []
    for name in CORRUPTIONS:
        if name == "unresolved_micromap":  # the validator does not know the extension
            continue
        paths.append(tmp_path / f"{name}.glb")
        paths[-1].write_bytes(_corrupt(name, glb))
    for path, rep in zip(paths, gltf_validator.reports(*paths), strict=True):
        assert rep["issues"]["numErrors"] > 0, path.name


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
def test_the_self_check_fails_on_corrupted_bytes(glb: bytes, name: str) -> None:
    report = gltf.check(_corrupt(name, glb))
    assert report["valid"] is False
    assert CORRUPTIONS[name] in {p["code"] for p in report["problems"]}, report["problems"]
    assert all(p["severity"] == "error" and p["message"] for p in report["problems"])


def test_the_self_check_reads_the_micromap_records(glb: bytes) -> None:
    js, bin_ = _glb_parts(glb)
    start, count = _records(js, bin_)
    assert count >= 2
    o0 = struct.unpack_from("<I", bin_, start)[0]
    cases = {
        "MICROMAP_RECORD": _set_record(js, bin_, 0, level=13),
        "MICROMAP_OVERLAP": _set_record(js, bin_, 1, offset=o0),
    }
    data_len = js["bufferViews"][_ext(js)["micromaps"][0]["data"]]["byteLength"]
    cases["MICROMAP_RECORD "] = _set_record(js, bin_, 0, offset=data_len)  # past the data
    for code, new_bin in cases.items():
        report = gltf.check(_glb(js, new_bin))
        assert code.strip() in {p["code"] for p in report["problems"]}, (code, report["problems"])
    # usage counts that do not add up; a micromapIndices entry naming no record
    bad = json.loads(json.dumps(js))
    _ext(bad)["micromaps"][0]["usageCounts"][0] += 1
    assert "MICROMAP_USAGE" in {p["code"] for p in gltf.check(_glb(bad, bin_))["problems"]}
    bad = json.loads(json.dumps(js))
    _prim_ext(bad)["micromapBaseTriangle"] = count
    assert "MICROMAP_INDICES" in {p["code"] for p in gltf.check(_glb(bad, bin_))["problems"]}
    bad = json.loads(json.dumps(js))
    bad["extensionsRequired"] = [gltf.OMM_EXTENSION]
    assert "EXTENSION_REQUIRED" in {p["code"] for p in gltf.check(_glb(bad, bin_))["problems"]}
    bad = json.loads(json.dumps(js))
    bad["extensionsUsed"].remove(gltf.OMM_EXTENSION)
    assert "EXTENSION_NOT_DECLARED" in {p["code"] for p in gltf.check(_glb(bad, bin_))["problems"]}


def test_the_self_check_never_raises_on_mutated_bytes(glb: bytes) -> None:
    """Random byte changes (in the JSON and the BIN chunk) give a report, never an exception."""
    rng = np.random.default_rng(12)
    js_end = 20 + struct.unpack_from("<I", glb, 12)[0]
    seen_invalid = 0
    for _ in range(300):
        b = bytearray(glb)
        for _ in range(int(rng.integers(1, 6))):
            pos = int(rng.integers(12, js_end)) if rng.random() < 0.7 else int(rng.integers(js_end, len(b)))
            b[pos] = int(rng.integers(0, 256))
        report = gltf.check(bytes(b))
        assert isinstance(report["valid"], bool) and report["valid"] == (not report["problems"])
        seen_invalid += not report["valid"]
    assert seen_invalid > 50  # the mutations are seen, not only survived
