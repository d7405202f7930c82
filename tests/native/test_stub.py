"""The hand-kept native/python/microbake/_native.pyi says what the module has.

``mypy.stubtest`` checks the names, classes, their members and whether a member is a
property (tests/native/stubtest_allowlist.txt lists what nanobind makes unlike a stub); it
cannot read a nanobind function's signature or an enum's values, so those are compared here
with ``__nb_signature__`` and the enums themselves.
"""

from __future__ import annotations

import ast
import enum
import re
import subprocess
import sys
from pathlib import Path

import pytest

import microbake
from microbake import _native

STUB = Path(microbake.__file__).parent / "_native.pyi"
ALLOWLIST = Path(__file__).parent / "stubtest_allowlist.txt"


def stub_tree() -> ast.Module:
    return ast.parse(STUB.read_text())


def stub_names() -> set[str]:
    names: set[str] = set()
    for node in stub_tree().body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return {n for n in names if not n.startswith("_")}


def test_stub_names_the_module() -> None:
    assert stub_names() == {n for n in dir(_native) if not n.startswith("_")}


def test_stubtest_passes() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "microbake._native", "--allowlist", str(ALLOWLIST)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def _native_parameters(fn: object) -> list[str]:
    """Parameter names from nanobind's signature text: ``def f(a: T, b: U = ...) -> R``."""
    text = fn.__nb_signature__[0][0]  # type: ignore[attr-defined]
    inner = text[text.index("(") + 1 : text.rindex(") ->")]
    names, depth, start = [], 0, 0
    for i, ch in enumerate(inner + ","):
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0:
            part = inner[start:i].strip()
            if part:
                names.append(re.split(r"[:=]", part)[0].strip())
            start = i + 1
    return names


def _stub_functions() -> dict[str, list[str]]:
    return {
        node.name: [a.arg for a in node.args.args]
        for node in stub_tree().body
        if isinstance(node, ast.FunctionDef) and not node.name.startswith("_")
    }


@pytest.mark.parametrize("name", sorted(_stub_functions()))
def test_function_parameters_match(name: str) -> None:
    assert _stub_functions()[name] == _native_parameters(getattr(_native, name))


def test_parameter_parser_reads_nested_types() -> None:
    # the ndarray annotations hold commas and brackets: the names must still come out right
    assert _native_parameters(_native.dispc1_compress_mesh) == [
        "indices",
        "levels",
        "values",
        "value_offsets",
        "layout",
        "options",
        "cancel",
    ]


def _stub_enums() -> dict[str, dict[str, int]]:
    out = {}
    for node in stub_tree().body:
        if isinstance(node, ast.ClassDef) and any(
            isinstance(b, ast.Attribute) and b.attr in ("Enum", "IntEnum") for b in node.bases
        ):
            out[node.name] = {
                s.targets[0].id: ast.literal_eval(s.value)  # type: ignore[attr-defined]
                for s in node.body
                if isinstance(s, ast.Assign)
            }
    return out


def test_enums_match() -> None:
    runtime = {
        n: {m.name: m.value for m in v}
        for n, v in vars(_native).items()
        if isinstance(v, type) and issubclass(v, enum.Enum)
    }
    assert _stub_enums() == runtime
    for name, members in runtime.items():  # IntEnum in the stub exactly when arithmetic at runtime
        base = next(n for n in stub_tree().body if isinstance(n, ast.ClassDef) and n.name == name).bases[0]
        assert (base.attr == "IntEnum") == issubclass(getattr(_native, name), int), (name, members)  # type: ignore[attr-defined]
