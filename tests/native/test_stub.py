"""The hand-kept native/python/microbake/_native.pyi lists exactly what the module has."""

from __future__ import annotations

import ast
from pathlib import Path

import microbake
from microbake import _native


def stub_names() -> set[str]:
    tree = ast.parse((Path(microbake.__file__).parent / "_native.pyi").read_text())
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
    return {n for n in names if not n.startswith("_")}


def test_stub_matches_module() -> None:
    module = {n for n in dir(_native) if not n.startswith("_")}
    assert stub_names() == module
