"""The omm pipeline function on its own (no Celery, no database): files in, outputs out."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from microbake import bary, gltf, images
from microbake.api.models import normalise_params
from microbake.worker.pipeline import run_pipeline

from .. import gltf_validator
from ..native.gltf_check import check

ABM = Path(__file__).resolve().parents[3] / "shared" / "assets" / "omm" / "AlphaBlendModeTest" / "glTF"


def _omm(tmp_path: Path, src: Path, **params):
    mesh = tmp_path / "in" / src.name
    mesh.parent.mkdir(parents=True)
    shutil.copyfile(src, mesh)
    work = tmp_path / "work"
    work.mkdir(parents=True)
    seen: list[tuple[float, str]] = []
    result = run_pipeline(
        "omm",
        {"mesh": mesh},
        {"mesh": src.name},
        normalise_params("omm", params),
        work,
        lambda p, s: seen.append((p, s)),
    )
    return result, {o.name: o for o in result.outputs}


def _glb(tmp_path: Path) -> Path:
    """AlphaBlendModeTest as one .glb (the shared asset is a .gltf with external files)."""
    path = tmp_path / "src" / "AlphaBlendModeTest.glb"
    gltf.load(ABM / "AlphaBlendModeTest.gltf").save(path)
    return path


def test_every_triangle_uniform_no_bary_a_warning_and_the_glb(tmp_path):
    result, out = _omm(tmp_path, _glb(tmp_path), level=0)
    assert sorted(out) == ["AlphaBlendModeTest.omm.glb", "preview.png", "stats.json"]  # no .bary
    warning = [w for w in result.stats["warnings"] if w.startswith("no .bary written")]
    assert len(warning) == 1 and "nothing to store: every triangle is uniform" in warning[0]
    assert warning == [w for w in json.loads(out["stats.json"].data)["warnings"] if w.startswith("no .bary")]
    assert result.validation["valid"] and result.validation["bary"] is None
    decoded = check(gltf.load_bytes(out["AlphaBlendModeTest.omm.glb"].data))
    assert all(s == ("special", 3) for p in decoded for s in p["states"])


def test_a_bary_when_there_is_something_to_store(tmp_path):
    result, out = _omm(tmp_path, _glb(tmp_path), level=3)
    assert "AlphaBlendModeTest.bary" in out and not any(w.startswith("no .bary") for w in result.stats["warnings"])
    assert not bary.validate(out["AlphaBlendModeTest.bary"].data) and result.validation["valid"]


def test_the_glb_validation_is_the_self_check_of_its_bytes(tmp_path):
    """The .omm.glb artifact's validation is gltf.check of the very bytes stored; glTF-Validator
    finds no error in them either."""
    for level in (0, 3):  # without and with a .bary
        result, out = _omm(tmp_path / f"l{level}", _glb(tmp_path / f"l{level}"), level=level)
        glb = out["AlphaBlendModeTest.omm.glb"]
        assert glb.validation == gltf.check(glb.data)
        assert glb.validation["valid"] and glb.validation["extension"] == gltf.OMM_EXTENSION
        assert glb.validation["micromaps"] >= 1 and glb.validation["primitives"] == 3
        assert result.validation["glb"] == glb.validation
        path = tmp_path / f"l{level}.glb"
        path.write_bytes(glb.data)
        gltf_validator.assert_valid(path)


def test_a_broken_glb_is_reported_invalid(tmp_path, monkeypatch):
    """The check can fail: bytes the writer got wrong give valid False, on the artifact and on
    the job (here the micromap records' bufferView is made to run past the buffer)."""
    inputs = {level: _glb(tmp_path / f"l{level}") for level in (0, 3)}
    real = gltf.Document.to_glb

    def broken(self: gltf.Document) -> bytes:
        ext = self.json["extensions"]["EXT_mesh_opacity_micromap"]["micromaps"][0]
        self.json["bufferViews"][ext["triangles"]]["byteLength"] += 1 << 20
        return real(self)

    monkeypatch.setattr(gltf.Document, "to_glb", broken)
    for level, src in inputs.items():
        result, out = _omm(tmp_path / f"l{level}", src, level=level)
        v = out["AlphaBlendModeTest.omm.glb"].validation
        assert v["valid"] is False and "BUFFER_VIEW_TOO_LONG" in {p["code"] for p in v["problems"]}
        assert result.validation["valid"] is False and result.validation["glb"] == v
        if level:  # the .bary itself is still valid, and says so on its own artifact
            assert out["AlphaBlendModeTest.bary"].validation["valid"] is True


def test_an_obj_with_nothing_to_store_has_no_file_to_validate(tmp_path):
    texture = tmp_path / "t.png"
    images.save_png(texture, np.full((4, 4, 4), 255, np.uint8))  # opaque everywhere
    obj = tmp_path / "in" / "quad.obj"
    obj.parent.mkdir()
    obj.write_text("vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 1/2 1/3\nf 1/1 1/3 1/4\n")
    work = tmp_path / "work"
    work.mkdir()
    result = run_pipeline(
        "omm",
        {"mesh": obj, "texture": texture},
        {"mesh": "quad.obj", "texture": "t.png"},
        normalise_params("omm", {"level": 2}),
        work,
        lambda p, s: None,
    )
    assert sorted(o.name for o in result.outputs) == ["preview.png", "stats.json"]
    assert result.validation["valid"] is None and result.validation["bary"] is None
    assert result.validation["glb"] is None
