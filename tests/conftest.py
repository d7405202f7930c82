"""Shared fixtures: the ../shared folder and the native tool builds the tests run."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"


def _shared() -> Path:
    if not (SHARED / "vectors").is_dir():
        pytest.fail(
            f"{SHARED} is missing: the tests read the specs, vectors and assets from ../shared "
            "beside the repository root",
            pytrace=False,
        )
    return SHARED


@pytest.fixture(scope="session")
def shared() -> Path:
    return _shared()


@pytest.fixture(scope="session")
def vectors(shared: Path) -> Path:
    return shared / "vectors"


def _werror() -> str:
    return "ON" if os.environ.get("MICROBAKE_WERROR", os.environ.get("CI", "")) in ("ON", "1", "true") else "OFF"


def _cmake_build(build_dir: Path, *defines: str, env: dict[str, str] | None = None) -> None:
    """Configures (once) and builds a native tree; fails the test with the compiler output."""
    cmd = [
        "cmake",
        "-S",
        str(ROOT / "native"),
        "-B",
        str(build_dir),
        "-DMICROBAKE_PYTHON=OFF",
        f"-DMICROBAKE_WERROR={_werror()}",
        *defines,
    ]
    if shutil.which("ninja"):
        cmd += ["-G", "Ninja"] if not (build_dir / "CMakeCache.txt").exists() else []
    for step in (cmd, ["cmake", "--build", str(build_dir), "--parallel", "2"]):
        r = subprocess.run(step, capture_output=True, text=True, env={**os.environ, **(env or {})})
        if r.returncode != 0:
            pytest.fail(f"{' '.join(step)} failed:\n{r.stdout[-4000:]}\n{r.stderr[-4000:]}", pytrace=False)


@pytest.fixture(scope="session")
def sanitizer_tools() -> Path:
    """build/asan: bary_check and bary_mutate with ASan + UBSan (gcc)."""
    build = ROOT / "build" / "asan"
    _cmake_build(build, "-DCMAKE_BUILD_TYPE=Debug", "-DMICROBAKE_TOOLS=ON", "-DMICROBAKE_SANITIZE=ON")
    return build


@pytest.fixture(scope="session")
def tsan_tools() -> Path:
    """build/tsan: threads_check with ThreadSanitizer (gcc)."""
    build = ROOT / "build" / "tsan"
    _cmake_build(build, "-DCMAKE_BUILD_TYPE=RelWithDebInfo", "-DMICROBAKE_TOOLS=ON", "-DMICROBAKE_TSAN=ON")
    return build


@pytest.fixture(scope="session")
def fuzzer() -> Path:
    """build/fuzz/bary_fuzz: the libFuzzer target (clang-14 from Debian; make test installs it)."""
    clang = shutil.which("clang++-14") or shutil.which("clang++")
    if clang is None:
        pytest.fail(
            "clang++-14 is not installed: run `make test` (it installs clang-14) or apt-get install "
            "clang-14 libclang-rt-14-dev",
            pytrace=False,
        )
    build = ROOT / "build" / "fuzz"
    _cmake_build(build, "-DCMAKE_BUILD_TYPE=RelWithDebInfo", "-DMICROBAKE_FUZZ=ON", f"-DCMAKE_CXX_COMPILER={clang}")
    return build / "bary_fuzz"
