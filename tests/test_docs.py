"""The docs describe the tree as it is."""

from __future__ import annotations

import subprocess
from pathlib import PurePosixPath

from .conftest import ROOT

ARCH = ROOT / "docs" / "architecture.md"
SKIP = {"LICENSE", "README.md", ".gitignore", ".clang-format", ".pre-commit-config.yaml", "__init__.py"}


def _tracked() -> list[str]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [p for p in out.splitlines() if not p.startswith(("tests/", "docs/"))]


def test_architecture_names_every_file() -> None:
    text = ARCH.read_text()
    missing = []
    for path in _tracked():
        name = PurePosixPath(path).name
        if (name in SKIP and path.count("/") <= 1) or name == "__init__.py":
            continue
        if path not in text and f"`{name}`" not in text and f"{name}`" not in text:
            missing.append(path)
    assert not missing, f"docs/architecture.md does not name: {', '.join(missing)}"


def test_architecture_names_no_file_that_is_gone() -> None:
    names = {PurePosixPath(p).name for p in _tracked()}
    text = ARCH.read_text()
    stale = []
    for token in text.split("`"):
        token = token.strip()
        source = "/" not in token and token.endswith((".py", ".cpp", ".h", ".sh", ".yml", ".mjs"))
        if source and PurePosixPath(token).name not in names:
            stale.append(token)
    assert not stale, f"docs/architecture.md names files that do not exist: {', '.join(stale)}"
