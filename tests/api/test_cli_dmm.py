"""`microbake dmm compress / decompress` as a CI hook calls them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from microbake import bary

from ..dmm_fixtures import displacement_bary
from .test_cli import run


def write(tmp_path: Path, name: str, data: bytes) -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_compress_json_validate_decompress(tmp_path: Path) -> None:
    data, _ = displacement_bary(w=6, h=6, level=5, kind="detail")
    src = write(tmp_path, "in.bary", data)
    out = tmp_path / "out.bary"
    r = run("dmm", "compress", str(src), "-o", str(out), "--psnr", "50", "--threads", "2", "--json")
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)
    assert stats["output"] == str(out) and stats["edge_mismatches"] == 0
    assert stats["psnr"] >= 50 and stats["bytes"] < len(data)
    assert {"bytes_per_micro_triangle", "ratio_vs_16bit", "rmse", "max_error", "histogram"} <= set(stats)
    assert run("bary", "validate", "--strict", str(out)).returncode == 0
    back = tmp_path / "back.bary"
    r = run("dmm", "decompress", str(out), "-o", str(back), "--layout", "umajor")
    assert r.returncode == 0, r.stderr
    assert run("bary", "validate", "--strict", str(back)).returncode == 0
    f = bary.open(back)
    assert f.values_info is not None and f.values_info.layout == bary.ValueLayout.UMAJOR
    # the same thread count independence the library promises, through the CLI
    out1 = tmp_path / "one.bary"
    assert run("dmm", "compress", str(src), "-o", str(out1), "--threads", "1").returncode == 0
    assert out1.read_bytes() == out.read_bytes()
    # any thread count: capped at the CPUs, the same bytes
    many = tmp_path / "many.bary"
    assert run("dmm", "compress", str(src), "-o", str(many), "--threads", "100000").returncode == 0
    assert many.read_bytes() == out.read_bytes()


def test_max_error_and_formats(tmp_path: Path) -> None:
    data, _ = displacement_bary(level=4, kind="noise")
    src = write(tmp_path, "in.bary", data)
    out = tmp_path / "out.bary"
    r = run("dmm", "compress", str(src), "-o", str(out), "--max-error", "0", "--formats", "lvl4,lvl3", "--json")
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)
    assert stats["max_error"] == 0 and stats["lossless"] is True
    assert {h["name"] for h in stats["histogram"]} <= {"lvl4_pack1024", "lvl3_pack512"}


def test_mesh_file(tmp_path: Path) -> None:
    data, indices = displacement_bary(level=3, with_indices=False)
    src = write(tmp_path, "in.bary", data)
    obj = tmp_path / "mesh.obj"
    obj.write_text("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in indices.tolist()))
    out = tmp_path / "out.bary"
    r = run("dmm", "compress", str(src), "-o", str(out))
    assert r.returncode == 1 and "--mesh" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()
    r = run("dmm", "compress", str(src), "-o", str(out), "--mesh", str(obj))
    assert r.returncode == 0, r.stderr
    assert "DispC1" in r.stdout


def test_errors_are_one_line_and_keep_existing_output(tmp_path: Path) -> None:
    out = tmp_path / "out.bary"
    out.write_bytes(b"keep me")
    r = run("dmm", "compress", str(tmp_path / "missing.bary"), "-o", str(out))
    assert r.returncode == 2 and "cannot read" in r.stderr
    bad = write(tmp_path, "bad.bary", b"not a bary file at all, no")
    r = run("dmm", "compress", str(bad), "-o", str(out))
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1
    data, _ = displacement_bary(level=3)
    src = write(tmp_path, "in.bary", data)
    r = run("dmm", "compress", str(src), "-o", str(out), "--psnr", "40", "--max-error", "3")
    assert r.returncode == 2 and "exclude" in r.stderr
    r = run("dmm", "compress", str(src), "-o", str(out), "--formats", "lvl9")
    assert r.returncode == 2 and "lvl9" in r.stderr
    r = run("dmm", "decompress", str(src), "-o", str(out))
    assert r.returncode == 1 and "not a DispC1" in r.stderr
    assert out.read_bytes() == b"keep me"  # nothing stored is lost on bad input
    assert run("dmm", "compress", str(src)).returncode == 2  # -o is required


def test_levels_more_than_one_apart_name_the_triangles(tmp_path: Path) -> None:
    levels = np.full(32, 3)
    levels[0] = 5
    data, _ = displacement_bary(level=3, levels=levels)
    src = write(tmp_path, "in.bary", data)
    r = run("dmm", "compress", str(src), "-o", str(tmp_path / "o.bary"))
    assert r.returncode == 1 and "(0, 1)" in r.stderr


def test_mesh_from_gltf_welds_duplicated_vertices(tmp_path: Path) -> None:
    """A glTF whose triangles each have their own three vertices (as seams make them):
    welding by POSITION gives back the shared edges, so the result equals the OBJ's."""
    import json

    data, indices = displacement_bary(level=3, with_indices=False)
    src = write(tmp_path, "in.bary", data)
    obj = tmp_path / "mesh.obj"
    obj.write_text("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in indices.tolist()))
    flat = indices.reshape(-1)
    pos = np.stack([flat % 97, flat // 97, np.zeros_like(flat)], axis=1).astype(np.float32)
    blob = pos.tobytes()
    (tmp_path / "m.bin").write_bytes(blob)
    gltf_doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "m.bin", "byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteLength": len(blob)}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
    }
    (tmp_path / "m.gltf").write_text(json.dumps(gltf_doc))
    a, b = tmp_path / "a.bary", tmp_path / "b.bary"
    assert run("dmm", "compress", str(src), "-o", str(a), "--mesh", str(obj)).returncode == 0
    r = run("dmm", "compress", str(src), "-o", str(b), "--mesh", str(tmp_path / "m.gltf"))
    assert r.returncode == 0, r.stderr
    assert a.read_bytes() == b.read_bytes()
    (tmp_path / "x.ply").write_text("ply\n")
    r = run("dmm", "compress", str(src), "-o", str(b), "--mesh", str(tmp_path / "x.ply"))
    assert r.returncode == 1 and ".obj, .gltf or .glb" in r.stderr


def test_compress_with_mips(tmp_path: Path) -> None:
    data, _ = displacement_bary(w=3, h=3, level=5)
    src = write(tmp_path, "in.bary", data)
    out = tmp_path / "out.bary"
    r = run("dmm", "compress", str(src), "-o", str(out), "--mips", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["mip_bytes"] == 18 * 24
    assert run("bary", "validate", "--strict", str(out)).returncode == 0
    f = bary.open(out)
    assert f.has("TriangleUncompressedMips") and f.has("UncompressedMips") and f.has("GroupUncompressedMips")
