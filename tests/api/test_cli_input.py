"""`microbake omm bake` on hostile inputs: one error line and exit 1, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from ..input_assets import SECRET, TRAVERSALS, quad_gltf
from .test_cli import run


def _one_error(stderr: str) -> str:
    errors = [line for line in stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in stderr, stderr
    return errors[0]


@pytest.mark.parametrize("uri", TRAVERSALS)
def test_a_uri_outside_the_folder_is_one_line_and_exit_1(tmp_path: Path, uri: str) -> None:
    path = quad_gltf(tmp_path / "asset", buffer_uri=uri)
    out = tmp_path / "out.glb"
    r = run("omm", "bake", str(path), "--level", "2", "-o", str(out))
    assert r.returncode == 1, r.stderr
    assert repr(uri) in _one_error(r.stderr)
    assert not out.exists()


def test_an_unused_image_outside_the_folder_is_refused_not_packed(tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")
    text = path.read_text().replace('"images": [', '"images": [{"uri": "../secret.bin"}, ', 1)
    path.write_text(text.replace('"source": 0', '"source": 1'))
    out = tmp_path / "out.glb"
    r = run("omm", "bake", str(path), "--level", "2", "-o", str(out))
    assert r.returncode == 1 and "'../secret.bin'" in _one_error(r.stderr)
    assert not out.exists() or SECRET not in out.read_bytes()


def test_a_missing_material_is_one_line_and_exit_1(tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")
    path.write_text(path.read_text().replace('"material": 0', '"material": 5'))
    r = run("omm", "bake", str(path), "--level", "2")
    assert r.returncode == 1 and "material 5 names no material" in _one_error(r.stderr)
