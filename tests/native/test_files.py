"""microbake.files: the one atomic writer (CLI outputs, glTF/.bary, blobs, broker messages)."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from microbake import files, gltf


def test_atomic_write_replaces_whole_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "deep" / "out.bin"
    files.atomic_write(target, b"first")
    files.atomic_write(target, b"second, longer")
    assert target.read_bytes() == b"second, longer"
    assert sorted(p.name for p in target.parent.iterdir()) == ["out.bin"]
    assert gltf.atomic_write is files.atomic_write  # the glTF writer is this one


def test_a_failed_write_keeps_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match="No space left"):
        files.atomic_write(target, b"new")
    assert target.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_atomic_file_streams_then_commits_or_aborts(tmp_path: Path) -> None:
    f = files.AtomicFile(tmp_path / "spool", "upload")
    assert f.path.name.startswith(".upload.") and f.path.parent == tmp_path / "spool"
    f.write(b"ab")
    f.write(memoryview(b"cd"))
    assert f.close() == f.path and f.path.read_bytes() == b"abcd"
    f.commit(tmp_path / "final")
    assert (tmp_path / "final").read_bytes() == b"abcd" and not list((tmp_path / "spool").iterdir())
    g = files.AtomicFile(tmp_path / "spool")
    g.write(b"x")
    g.abort()
    assert not list((tmp_path / "spool").iterdir())
    with pytest.raises(ValueError, match="closed"):
        g.write(b"y")


def test_tmp_dir_keeps_temporaries_out_of_the_target_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    renamed: list[tuple[Path, Path]] = []
    real = os.replace

    def spy(src: str, dst: str) -> None:
        renamed.append((Path(src), Path(dst)))
        real(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    files.atomic_write(tmp_path / "blobs" / "ab", b"data", tmp_dir=tmp_path / "tmp")
    [(src, dst)] = renamed
    assert src.parent == tmp_path / "tmp" and src.name.startswith(".ab.") and dst == tmp_path / "blobs" / "ab"
    assert dst.read_bytes() == b"data" and not os.listdir(tmp_path / "tmp")


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_the_mode_is_what_open_gives(tmp_path: Path, umask: int) -> None:
    old = os.umask(umask)
    try:
        files.atomic_write(tmp_path / "a", b"1")
        f = files.AtomicFile(tmp_path, "b")
        f.commit(tmp_path / "b")
    finally:
        os.umask(old)
    assert {(tmp_path / n).stat().st_mode & 0o777 for n in "ab"} == {0o666 & ~umask}
