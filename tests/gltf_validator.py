"""Khronos glTF-Validator (npm ``gltf-validator``, installed by ``make test`` into
tools/gltf-validator) run under Node over files: the independent check of every glTF/GLB
the project writes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

TOOL = Path(__file__).resolve().parents[1] / "tools" / "gltf-validator"
SCRIPT = TOOL / "validate.mjs"


def reports(*paths: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """glTF-Validator's report of each file, in order (one Node process for all)."""
    node = shutil.which("node")
    if node is None or not (TOOL / "node_modules" / "gltf-validator").is_dir():
        raise RuntimeError("glTF-Validator is not installed: run `make node-deps` (make test does)")
    r = subprocess.run([node, str(SCRIPT), *map(str, paths)], capture_output=True, text=True, timeout=600, check=False)
    if r.returncode != 0:
        raise RuntimeError(f"glTF-Validator failed ({r.returncode}): {r.stderr.strip()}")
    out: list[dict[str, Any]] = json.loads(r.stdout)
    return out


def errors(report: dict[str, Any]) -> list[dict[str, Any]]:
    return [m for m in report["issues"]["messages"] if m["severity"] == 0]


def assert_valid(*paths: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Every file has 0 errors (warnings and infos allowed); returns the reports."""
    got = reports(*paths)
    for path, rep in zip(paths, got, strict=True):
        assert rep["issues"]["numErrors"] == 0, f"{path}: {errors(rep)}"
    return got
