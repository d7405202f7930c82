"""Settings from the environment and a TOML file (the environment wins)."""

from __future__ import annotations

from pathlib import Path

import pytest

from microbake.service.config import Token, load_settings


def test_defaults_live_under_the_data_dir(tmp_path: Path) -> None:
    s = load_settings(env={"MICROBAKE_DATA_DIR": str(tmp_path)})
    assert s.database_url == f"sqlite:///{tmp_path / 'microbake.db'}"
    assert s.broker_url == "filesystem://" and s.embedded_broker and s.store == "fs" and s.tokens == ()
    assert s.job_soft_time_limit < s.job_time_limit


def test_toml_file_and_environment(tmp_path: Path) -> None:
    cfg = tmp_path / "mb.toml"
    cfg.write_text(
        'broker_url = "redis://r:6379/0"\nmax_upload_bytes = 1234\n'
        '[[tokens]]\ntoken = "t1"\nscope = "write"\n[[tokens]]\ntoken = "t2"\nscope = "read"\n'
    )
    s = load_settings(env={"MICROBAKE_CONFIG": str(cfg), "MICROBAKE_MAX_UPLOAD_BYTES": "99"})
    assert s.broker_url == "redis://r:6379/0" and not s.embedded_broker
    assert s.max_upload_bytes == 99  # the environment wins
    assert s.tokens == (Token("t1", "write"), Token("t2", "read"))
    s2 = load_settings(env={"MICROBAKE_TOKENS": "read:a, write:b"})
    assert s2.tokens == (Token("a", "read"), Token("b", "write"))


def test_bad_tokens_are_refused() -> None:
    with pytest.raises(ValueError, match="read:TOKEN or write:TOKEN"):
        load_settings(env={"MICROBAKE_TOKENS": "admin:x"})


def test_gc_command(tmp_path: Path) -> None:
    import json
    import os
    import subprocess
    import sys

    from microbake.service.store import FileStore

    FileStore(tmp_path / "blobs").put_bytes(b"orphan")
    env = dict(os.environ, MICROBAKE_DATA_DIR=str(tmp_path))
    exe = str(Path(sys.executable).parent / "microbake")
    keep = subprocess.run([exe, "gc"], env=env, capture_output=True, text=True, timeout=60)
    assert keep.returncode == 0 and json.loads(keep.stdout)["blobs_removed"] == 0  # younger than the retention
    now = subprocess.run([exe, "gc", "--retention", "0"], env=env, capture_output=True, text=True, timeout=60)
    assert now.returncode == 0 and json.loads(now.stdout) == {
        "jobs_removed": 0,
        "assets_removed": 0,
        "blobs_removed": 1,
        "work_folders_removed": 0,
    }


def test_allowed_hosts_and_cors_origins(tmp_path: Path) -> None:
    from microbake.service.guard import host_check

    s = load_settings(
        env={"MICROBAKE_ALLOWED_HOSTS": "Mb.Example:8000, other", "MICROBAKE_CORS_ORIGINS": "https://d.x/"}
    )
    assert s.allowed_hosts == ("mb.example:8000", "other") and s.cors_origins == ("https://d.x",)
    assert host_check(s.allowed_hosts, ("127.0.0.1", 8000)) == {"mb.example:8000", "other"}
    default = host_check((), ("127.0.0.1", 8123))
    assert default == {"127.0.0.1:8123", "localhost:8123", "[::1]:8123"}
    assert host_check((), ("0.0.0.0", 80)) is None and host_check(("*",), ("127.0.0.1", 1)) is None
