"""A short libFuzzer run of the .bary parser (clang-14, ASan + UBSan), seeded with the vectors."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from microbake import dmm

from ..dmm_fixtures import displacement_bary

FUZZ_SECONDS = 20


def test_libfuzzer_short_run(fuzzer: Path, vectors: Path, tmp_path: Path) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    for f in sorted((vectors / "bary").glob("*/*.bary")):
        shutil.copy(f, corpus / f.name)
    # and one with packed mips, which no shared vector has (the validator's mip checks)
    data, _ = displacement_bary(w=1, h=1, level=4)
    (corpus / "dispc1_mips.bary").write_bytes(dmm.compress_bary(data, mips=True)[0])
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
