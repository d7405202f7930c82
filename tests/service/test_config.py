"""Settings from the environment and a TOML file (the environment wins)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from microbake.service.config import ConfigError, Settings, Token, load_settings


@pytest.fixture
def env(monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    """A clean MICROBAKE_* environment; ``env(NAME=value, ...)`` sets variables."""
    for k in list(os.environ):
        if k.startswith("MICROBAKE_"):
            monkeypatch.delenv(k)

    def put(**values: str) -> None:
        for k, v in values.items():
            monkeypatch.setenv(f"MICROBAKE_{k}", v)

    return put


def test_defaults_live_under_the_data_dir(tmp_path: Path, env) -> None:  # type: ignore[no-untyped-def]
    env(DATA_DIR=str(tmp_path))
    s = load_settings()
    assert isinstance(s, Settings) and s.data_dir == tmp_path.resolve()
    assert s.database_url == f"sqlite:///{tmp_path / 'microbake.db'}"
    assert s.broker_url == "filesystem://" and s.embedded_broker and s.store == "fs" and s.tokens == ()
    assert s.job_soft_time_limit == s.job_time_limit - 30 == 1770
    # the documented defaults (docs/configuration.md)
    assert (s.max_upload_bytes, s.heartbeat_seconds, s.stale_after, s.max_attempts) == (1 << 30, 2.0, 30.0, 3)
    assert (s.max_unpacked_bytes, s.max_zip_members, s.max_image_pixels, s.max_triangles) == (
        1 << 31, 10_000, 1 << 28, 1 << 24
    )  # fmt: skip
    assert (s.min_free_bytes, s.max_concurrent_uploads, s.max_job_body_bytes) == (64 << 20, 64, 1 << 20)
    assert s.s3_endpoint_url is None and s.s3_prefix == "blobs/" and s.allowed_hosts == s.cors_origins == ()
    hash(s)  # frozen, hashable


def test_flags_win_over_the_environment(tmp_path: Path, env) -> None:  # type: ignore[no-untyped-def]
    env(DATA_DIR="/nowhere", JOB_TIME_LIMIT="100", S3_ENDPOINT_URL="", BAKE_THREADS="4", GC_INTERVAL="0")
    s = load_settings({"data_dir": str(tmp_path), "store": None})
    assert s.data_dir == tmp_path.resolve() and s.store == "fs"
    assert s.job_time_limit == 100 and s.job_soft_time_limit == 70 and s.s3_endpoint_url is None
    assert s.bake_threads == 4 and s.gc_interval == 0  # 0: a collection every reaper pass


def test_toml_file_and_environment(tmp_path: Path, env) -> None:  # type: ignore[no-untyped-def]
    cfg = tmp_path / "mb.toml"
    cfg.write_text(
        'broker_url = "redis://r:6379/0"\nmax_upload_bytes = 1234\ncors_origins = ["https://A.x/"]\n'
        '[[tokens]]\ntoken = "t1"\nscope = "write"\n[[tokens]]\ntoken = "t2"\nscope = "read"\n'
    )
    env(CONFIG=str(cfg), MAX_UPLOAD_BYTES="99")
    s = load_settings()
    assert s.broker_url == "redis://r:6379/0" and not s.embedded_broker
    assert s.max_upload_bytes == 99  # the environment wins
    assert s.tokens == (Token("t1", "write"), Token("t2", "read")) and s.cors_origins == ("https://a.x",)
    env(TOKENS="read:a, write:b")
    assert load_settings().tokens == (Token("a", "read"), Token("b", "write"))


def test_bad_tokens_are_refused_without_showing_them(env) -> None:  # type: ignore[no-untyped-def]
    env(TOKENS="admin:secret-value")
    with pytest.raises(ConfigError, match="MICROBAKE_TOKENS: entries are read:TOKEN or write:TOKEN") as e:
        load_settings()
    assert "secret-value" not in str(e.value).split("not ")[0] and "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("MAX_UPLOAD_BYTES", "lots", "MICROBAKE_MAX_UPLOAD_BYTES: Input should be a valid integer.*'lots'"),
        ("HEARTBEAT_SECONDS", "0", "MICROBAKE_HEARTBEAT_SECONDS: Input should be greater than 0"),
        ("STORE", "ftp", "MICROBAKE_STORE: Input should be 'fs' or 's3'.*'ftp'"),
        ("WORKER_CONCURRENCY", "-1", "MICROBAKE_WORKER_CONCURRENCY: Input should be greater than or equal to 1"),
    ],
)
def test_invalid_values_are_one_clear_error(env, name: str, value: str, message: str) -> None:  # type: ignore[no-untyped-def]
    env(**{name: value})
    with pytest.raises(ConfigError, match=message) as e:
        load_settings()
    assert "\n" not in str(e.value)


def test_config_file_problems(tmp_path: Path, env) -> None:  # type: ignore[no-untyped-def]
    env(CONFIG=str(tmp_path / "missing.toml"))
    with pytest.raises(ConfigError, match=r"MICROBAKE_CONFIG: cannot read .*missing\.toml"):
        load_settings()
    bad = tmp_path / "bad.toml"
    bad.write_text("max_upload_bytes = \n")
    env(CONFIG=str(bad))
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_settings()
    typo = tmp_path / "typo.toml"
    typo.write_text('max_upload_byte = 5\nstale_after = "soon"\n')
    env(CONFIG=str(typo))
    with pytest.raises(ConfigError, match=r"stale_after in .*typo\.toml: Input should be a valid number") as e:
        load_settings()
    assert "typo.toml: unknown setting 'max_upload_byte'" in str(e.value)


def test_serve_refuses_to_start_on_an_invalid_setting(tmp_path: Path) -> None:
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.startswith("MICROBAKE_")}
    env.update(MICROBAKE_DATA_DIR=str(tmp_path), MICROBAKE_STALE_AFTER="never")
    exe = str(Path(sys.executable).parent / "microbake")
    for cmd in (["serve", "--port", "0"], ["worker"], ["gc"]):
        run = subprocess.run([exe, *cmd], env=env, capture_output=True, text=True, timeout=60)
        assert run.returncode == 2, (cmd, run.stderr)
        assert run.stderr.count("\n") == 1 and "MICROBAKE_STALE_AFTER: Input should be a valid number" in run.stderr


def test_the_worker_limits_default_to_the_settings() -> None:
    from microbake.worker.pipeline import InputLimits

    s = Settings(max_triangles=7)
    assert InputLimits.from_settings(s) == InputLimits(max_triangles=7)
    assert InputLimits().max_unpacked_bytes == Settings().max_unpacked_bytes == 1 << 31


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


def test_allowed_hosts_and_cors_origins(tmp_path: Path, env) -> None:  # type: ignore[no-untyped-def]
    from microbake.service.guard import host_check

    env(ALLOWED_HOSTS="Mb.Example:8000, other", CORS_ORIGINS="https://d.x/")
    s = load_settings()
    assert s.allowed_hosts == ("mb.example:8000", "other") and s.cors_origins == ("https://d.x",)
    assert host_check(s.allowed_hosts, ("127.0.0.1", 8000)) == {"mb.example:8000", "other"}
    default = host_check((), ("127.0.0.1", 8123))
    assert default == {"127.0.0.1:8123", "localhost:8123", "[::1]:8123"}
    assert host_check((), ("0.0.0.0", 80)) is None and host_check(("*",), ("127.0.0.1", 1)) is None
