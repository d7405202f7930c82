"""`microbake omm bake` as a pipeline hook calls it: outputs, exit codes, one-line errors."""

from __future__ import annotations

import json
import stat
import subprocess
from pathlib import Path

import numpy as np
import pytest

from microbake import bary, gltf

from .. import gltf_validator
from ..dmm_fixtures import displacement_bary
from ..native.gltf_check import check, check_glb_container
from .test_cli import EXE, run

ASSETS = Path(__file__).resolve().parents[3] / "shared" / "assets" / "omm"
GVF = ASSETS / "GlassVaseFlowers" / "glTF" / "GlassVaseFlowers.gltf"
LEAF_PNG = ASSETS / "GlassVaseFlowers" / "glTF" / "shrub_sorrel_01_color_1k.png"


def test_bake_glb_with_every_side_output(tmp_path: Path) -> None:
    out = tmp_path / "flowers.glb"
    r = run(
        "omm",
        "bake",
        str(GVF),
        "--auto",
        "--max-level",
        "6",
        "-o",
        str(out),
        "--raw-dir",
        str(tmp_path / "raw"),
        "--stats-json",
        str(tmp_path / "s.json"),
        "--preview",
        str(tmp_path / "p.png"),
        "--threads",
        "2",
    )
    assert r.returncode == 0, r.stderr
    assert "BLEND is not baked" in r.stderr and r.stderr.startswith("warning:")
    check_glb_container(out.read_bytes())
    check(gltf.load(out))
    stats = json.loads((tmp_path / "s.json").read_text())
    (p,) = stats["primitives"]
    assert p["material"] == "Flowers" and p["omm_count"] > 0 and 0.9 < p["known_coverage"] <= 1
    raw = sorted(x.name for x in (tmp_path / "raw").iterdir())
    assert raw == [
        f"000_mesh0_prim0.{n}"
        for n in ("array.bin", "array_usage.bin", "descriptors.bin", "index_usage.bin", "indices.bin", "json")
    ]
    desc = (tmp_path / "raw" / "000_mesh0_prim0.descriptors.bin").read_bytes()
    assert len(desc) == 8 * p["omm_count"]
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("args", [["--level", "4"], ["--auto", "--max-level", "5", "--format", "2"]])
def test_glb_and_gltf_outputs_pass_glTF_Validator(tmp_path: Path, args: list[str]) -> None:
    outputs = [tmp_path / "glb" / "flowers.glb", tmp_path / "gltf" / "flowers.gltf"]
    for out in outputs:
        r = run("omm", "bake", str(GVF), *args, "-o", str(out))
        assert r.returncode == 0, r.stderr
        assert gltf.check(out.read_bytes(), base=out.parent)["valid"]
    gltf_validator.assert_valid(*outputs)


def test_bake_bary_validates_and_json(tmp_path: Path) -> None:
    out = tmp_path / "f.bary"
    r = run("omm", "bake", str(GVF), "--level", "4", "--format", "2", "-o", str(out), "--json")
    assert r.returncode == 0, r.stderr
    stats = json.loads(r.stdout)
    assert stats["primitives"][0]["format"] == 2
    assert run("bary", "validate", "--strict", str(out)).returncode == 0
    assert bary.open(out).groups is not None


def test_obj_and_texture(tmp_path: Path) -> None:
    (tmp_path / "m.obj").write_text("vt 0.1 0.1\nvt 0.9 0.1\nvt 0.1 0.9\nv 0 0 0\nf 1/1 1/2 1/3\n")
    out = tmp_path / "m.bary"
    r = run("omm", "bake", str(tmp_path / "m.obj"), "--texture", str(LEAF_PNG), "--level", "7", "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert run("bary", "validate", "--strict", str(out)).returncode == 0


def test_errors_are_one_line_with_exit_codes(tmp_path: Path) -> None:
    (tmp_path / "nouv.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "bad.png").write_bytes(b"nope")
    (tmp_path / "m.obj").write_text("vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 1/2 1/3\n")
    keep = tmp_path / "keep.bary"
    keep.write_bytes(b"old")
    cases = [
        (("omm", "bake", str(tmp_path / "nouv.obj"), "--texture", str(LEAF_PNG)), 1, "no texture coordinates"),
        (("omm", "bake", str(tmp_path / "m.obj"), "--texture", str(tmp_path / "bad.png")), 2, "cannot read texture"),
        (("omm", "bake", str(GVF), "--level", "13"), 2, "0..12"),
        # the budget fits only at level 0, where every triangle is a special index: no .bary
        (
            ("omm", "bake", str(GVF), "--level", "6", "--max-array-bytes", "1", "--format", "4", "-o", str(keep)),
            1,
            "nothing to store: every triangle is uniform",
        ),
        (("omm", "bake", str(tmp_path / "missing.glb")), 2, "no such file"),
        (("omm", "bake", str(GVF), "-o", str(tmp_path / "x.png")), 2, ".gltf, .glb or .bary"),
        (("omm", "bake", str(GVF), "--address", "tile"), 2, "--address"),
    ]
    for args, code, message in cases:
        r = run(*args)
        assert r.returncode == code, (args, r.stderr)
        if code:
            errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
            assert len(errors) == 1 and message in errors[0], r.stderr
    assert keep.read_bytes() == b"old"  # the refused .bary left the existing file alone


def test_budget_too_small_keeps_the_existing_output(tmp_path: Path) -> None:
    keep = tmp_path / "keep.bary"
    keep.write_bytes(b"old")
    r = run("omm", "bake", str(GVF), "--level", "6", "--max-array-bytes", "1", "-o", str(keep))
    assert r.returncode == 1  # level 0 is all special indices: 0 bytes fit, nothing to store
    assert "nothing to store" in r.stderr and keep.read_bytes() == b"old"
    (tmp_path / "m.obj").write_text("vt 0.1 0.1\nvt 0.9 0.1\nvt 0.1 0.9\nf 1/1 1/2 1/3\n")
    rng = np.random.default_rng(0)
    noise = np.dstack([np.zeros((64, 64, 3), np.uint8), (rng.random((64, 64)) * 255).astype(np.uint8)])
    from microbake import images

    images.save_png(tmp_path / "noise.png", noise)
    r = run(
        "omm",
        "bake",
        str(tmp_path / "m.obj"),
        "--texture",
        str(tmp_path / "noise.png"),
        "--level",
        "4",
        "--max-array-bytes",
        "0",
        "--no-special-indices",
        "-o",
        str(keep),
    )
    assert r.returncode == 1 and "array budget too small" in r.stderr
    assert keep.read_bytes() == b"old"


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_outputs_get_the_mode_open_would_give(tmp_path: Path, umask: int) -> None:
    """Every file the CLI writes is 0o666 less the umask (a temporary file's 0o600 had
    survived the rename into place)."""

    def run_masked(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([EXE, *args], capture_output=True, text=True, timeout=60, umask=umask)

    r = run_masked(
        "omm", "bake", str(GVF), "--level", "2", "-o", str(tmp_path / "a.glb"),
        "--stats-json", str(tmp_path / "a.json"), "--preview", str(tmp_path / "a.png"),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert run_masked("omm", "bake", str(GVF), "--level", "2", "-o", str(tmp_path / "b.gltf")).returncode == 0
    assert run_masked("omm", "bake", str(GVF), "--level", "2", "-o", str(tmp_path / "c.bary")).returncode == 0
    src = tmp_path / "src" / "in.bary"
    src.parent.mkdir()
    src.write_bytes(displacement_bary(w=2, h=2, level=3)[0])
    r = run_masked("dmm", "compress", str(src), "-o", str(tmp_path / "d.bary"))
    assert r.returncode == 0, r.stderr
    names = ["a.glb", "a.json", "a.png", "b.gltf", "b.bin", "c.bary", "d.bary"]
    modes = {n: stat.S_IMODE((tmp_path / n).stat().st_mode) for n in names}
    assert modes == dict.fromkeys(names, 0o666 & ~umask)
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


ABM = ASSETS / "AlphaBlendModeTest" / "glTF" / "AlphaBlendModeTest.gltf"


@pytest.mark.parametrize("args", [["--level", "0"], ["--level", "4", "--max-array-bytes", "0"]])
def test_bary_with_nothing_to_store_is_refused(tmp_path: Path, args: list[str]) -> None:
    out = tmp_path / "x.bary"
    r = run("omm", "bake", str(ABM), *args, "-o", str(out))
    assert r.returncode == 1
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert errors == [r.stderr.splitlines()[-1]]  # one line, the last
    assert errors[0].startswith(f"error: {out}: nothing to store: every triangle is uniform")
    assert list(tmp_path.iterdir()) == []  # no file, no temporary file
    # the glTF output carries the special indices
    r = run("omm", "bake", str(ABM), *args, "-o", str(tmp_path / "x.glb"))
    assert r.returncode == 0, r.stderr
    decoded = check(gltf.load(tmp_path / "x.glb"))
    assert decoded and all(kind == "special" for p in decoded for kind, _ in p["states"])
