"""The omm pipeline function on its own (no Celery, no database): files in, outputs out."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from microbake import bary, gltf
from microbake.api.models import normalise_params
from microbake.worker.pipeline import run_pipeline

from ..native.gltf_check import check

ABM = Path(__file__).resolve().parents[3] / "shared" / "assets" / "omm" / "AlphaBlendModeTest" / "glTF"


def _omm(tmp_path: Path, src: Path, **params):
    mesh = tmp_path / "in" / src.name
    mesh.parent.mkdir()
    shutil.copyfile(src, mesh)
    work = tmp_path / "work"
    work.mkdir()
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
