"""The `microbake bary` commands, run as the console script a CI hook would call."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

EXE = shutil.which("microbake", path=str(Path(sys.executable).parent)) or "microbake"


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def valid(vectors: Path) -> list[Path]:
    return sorted((vectors / "bary" / "valid").glob("*.bary"))


@pytest.fixture(scope="module")
def invalid(vectors: Path) -> Path:
    return vectors / "bary" / "invalid"


def test_validate_all_valid_strict(valid: list[Path]) -> None:
    r = run("bary", "validate", "--strict", *map(str, valid))
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.count(": valid") == len(valid)


def test_validate_invalid_exit_1(invalid: Path) -> None:
    r = run("bary", "validate", str(invalid / "bad_valuecount.bary"))
    assert r.returncode == 1
    assert "INVALID" in r.stdout and "values_size" in r.stdout


def test_trailing_bytes_only_fails_strict(invalid: Path) -> None:
    f = str(invalid / "trailing_bytes.bary")
    lax = run("bary", "validate", f)
    assert lax.returncode == 0 and "warning: trailing_bytes" in lax.stdout
    strict = run("bary", "validate", "--strict", f)
    assert strict.returncode == 1 and "strict: trailing_bytes" in strict.stdout


def test_validate_json(valid: list[Path], invalid: Path) -> None:
    r = run("bary", "validate", "--json", "--strict", str(valid[0]), str(invalid / "bad_triangle_range.bary"))
    assert r.returncode == 1
    doc = json.loads(r.stdout)
    assert doc["valid"] is False and doc["strict"] is True
    ok, bad = doc["files"]
    assert ok["valid"] is True and ok["problems"] == []
    (p,) = bad["problems"]
    assert {k: p[k] for k in ("code", "severity", "property", "group", "triangle")} == {
        "code": "triangle_range",
        "severity": "error",
        "property": "Triangles",
        "group": 0,
        "triangle": 1,
    }
    assert p["message"]


def test_every_invalid_file_fails_strict(invalid: Path) -> None:
    files = sorted(invalid.glob("*.bary"))
    r = run("bary", "validate", "--strict", "--json", *map(str, files))
    assert r.returncode == 1
    assert all(not f["valid"] for f in json.loads(r.stdout)["files"])


def test_unreadable_file_exit_2(tmp_path: Path, valid: list[Path]) -> None:
    r = run("bary", "validate", str(valid[0]), str(tmp_path / "missing.bary"))
    assert r.returncode == 2
    assert "cannot read" in r.stderr and "missing.bary" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = run("bary", "info", str(tmp_path))
    assert r.returncode == 2 and "is a directory" in r.stderr


def test_usage_errors_exit_2() -> None:
    assert run("bary", "validate").returncode == 2
    assert run("bary", "validate", "--bogus", "x").returncode == 2
    assert run("bary", "frobnicate").returncode == 2


def test_info_on_invalid_file_is_one_line(invalid: Path) -> None:
    r = run("bary", "info", str(invalid / "bad_magic.bary"))
    assert r.returncode == 1
    assert len(r.stderr.strip().splitlines()) == 1 and "magic" in r.stderr


# What ../shared/vectors/bary/README.md says of each valid file: bytes, value format, layout,
# frequency, value count, (level, block format, triangles), TriangleMinMaxs, mesh properties.
# (The lvl5 file's README row names only the level; 924 bytes leave room for one 128-byte
# lvl5 block per triangle, nothing else.)
MESH = {
    "MeshDisplacementDirectionBounds": "RG32_SFLOAT",
    "MeshDisplacementDirections": "RGB32_SFLOAT",
    "MeshTriangleFlags": "R8_UINT",
}
# fmt: off
R11, DC1, OC1, BIRD = "R11_UNORM_PACK16", "DISPC1_R11_UNORM_BLOCK", "OPAC1_RX_UINT_BLOCK", "bird_curve"
README_FACTS: dict[str, tuple[Any, ...]] = {
    "disp_r11_bird_lvl2_2tri":     (476, R11, BIRD, "per_vertex", 30, (2, 0, 2), True, {}),
    "disp_r11_umajor_lvl2_2tri":   (476, R11, "umajor", "per_vertex", 30, (2, 0, 2), True, {}),
    "disp_r11_bird_lvl2_2tri_meshprops": (798, R11, BIRD, "per_vertex", 30, (2, 0, 2), True, MESH),
    "disp_dispc1_bird_lvl3_2tri":  (796, DC1, BIRD, "per_vertex", 128, (3, 1, 2), True, {}),
    "disp_dispc1_bird_lvl5_2tri":  (924, DC1, BIRD, "per_vertex", 256, (5, 3, 2), True, {}),
    "opacity_1bit_bird_lvl2_2tri": (480, OC1, BIRD, "per_triangle", 4, (2, 1, 2), False, {}),
    "opacity_2bit_bird_lvl3_2tri": (508, OC1, BIRD, "per_triangle", 32, (3, 2, 2), False, {}),
}
# fmt: on


def test_info_json_agrees_with_the_readme(valid: list[Path]) -> None:
    assert {p.stem for p in valid} == set(README_FACTS)
    for path in valid:
        size, fmt, layout, freq, count, hist, minmax, mesh = README_FACTS[path.stem]
        r = run("bary", "info", "--json", str(path))
        assert r.returncode == 0, r.stderr
        info = json.loads(r.stdout)
        assert info["bytes"] == size == path.stat().st_size
        v = info["values"]
        assert (v["format"], v["layout"], v["frequency"], v["count"]) == (fmt, layout, freq, count)
        assert info["triangles"] == 2
        assert [(h["subdiv_level"], h["block_format"], h["count"]) for h in info["histogram"]] == [hist]
        assert info["levels"] == {"min": hist[0], "max": hist[0]}
        assert ("min_max" in info and info["min_max"]["source"] == "TriangleMinMaxs") == minmax
        assert {p["name"]: p["format"] for p in info["properties"] if p["name"].startswith("Mesh")} == mesh
    # min/max read from the annotated file
    info = json.loads(run("bary", "info", "--json", str(valid[2])).stdout)
    assert info["min_max"] == {"source": "TriangleMinMaxs", "min": 700, "max": 1801}


def test_info_text(valid: list[Path]) -> None:
    r = run("bary", "info", str(valid[0]))
    assert r.returncode == 0
    assert "DISPC1_R11_UNORM_BLOCK" in r.stdout and "lvl3_pack512" in r.stdout
