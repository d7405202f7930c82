"""A short libFuzzer run of the .bary parser (clang-14, ASan + UBSan), seeded with the vectors."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

FUZZ_SECONDS = 20


def test_libfuzzer_short_run(fuzzer: Path, vectors: Path, tmp_path: Path) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for f in sorted((vectors / "bary").glob("*/*.bary")):
        shutil.copy(f, corpus / f.name)
    r = subprocess.run(
        [
            str(fuzzer),
            f"-max_total_time={FUZZ_SECONDS}",
            "-max_len=4096",
            "-seed=1",
            f"-artifact_prefix={tmp_path}/",
            str(corpus),
        ],
        capture_output=True,
        text=True,
        timeout=FUZZ_SECONDS + 120,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    assert "Done" in r.stderr
    assert not list(tmp_path.glob("crash-*")) and not list(tmp_path.glob("leak-*"))
