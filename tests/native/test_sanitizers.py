"""The parser under ASan + UBSan (gcc): the vector verdicts, then random byte mutations; the
threaded entry points under ThreadSanitizer."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

from microbake import bary

ASAN_ENV = {
    "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
    "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1",
}


def all_vector_files(vectors: Path) -> list[Path]:
    files = sorted((vectors / "bary").glob("*/*.bary"))
    assert len(files) == 18
    return files


def test_sanitized_parser_agrees_with_the_module_on_every_vector(sanitizer_tools: Path, vectors: Path) -> None:
    files = all_vector_files(vectors)
    r = subprocess.run(
        [str(sanitizer_tools / "bary_check"), *map(str, files)], capture_output=True, text=True, env=ASAN_ENV
    )
    assert r.returncode == 0, r.stderr
    assert "ERROR: AddressSanitizer" not in r.stderr and "runtime error" not in r.stderr
    lines = [json.loads(line) for line in r.stdout.splitlines()]
    assert [Path(x["file"]) for x in lines] == files
    for x, path in zip(lines, files, strict=True):
        expected = [(p.code, 0 if p.severity == "error" else 1, p.group, p.triangle) for p in bary.validate(path)]
        got = [(c, s, -1 if g < 0 else g, -1 if t < 0 else t) for c, s, _prop, g, t in x["problems"]]
        expected = [(c, s, -1 if g is None else g, -1 if t is None else t) for c, s, g, t in expected]
        assert got == expected, path.name


def test_random_mutations_under_sanitizers(sanitizer_tools: Path, vectors: Path) -> None:
    seeds = sorted((vectors / "bary" / "valid").glob("*.bary"))
    r = subprocess.run(
        [str(sanitizer_tools / "bary_mutate"), "200000", "20261214", *map(str, seeds)],
        capture_output=True,
        text=True,
        env=ASAN_ENV,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    assert "200000 mutations, no crash" in r.stdout
    assert "runtime error" not in r.stderr


def test_threaded_entry_points_under_thread_sanitizer(tsan_tools: Path) -> None:
    """DispC1 compress/decompress and the OMM baker at 1-4 threads: no data race reported,
    every output equal to the one-thread one."""
    r = subprocess.run(
        [str(tsan_tools / "threads_check"), "2"],
        capture_output=True,
        text=True,
        env={"TSAN_OPTIONS": "halt_on_error=1:second_deadlock_stack=1"},
        timeout=600,
    )
    assert "WARNING: ThreadSanitizer" not in r.stderr, r.stderr[-6000:]
    assert r.returncode == 0, r.stdout + r.stderr[-4000:]
    assert "2 rounds, 0 differences" in r.stdout
