"""Configuration: environment variables, optionally a TOML file; see docs/configuration.md.

Every setting has an environment variable ``MICROBAKE_<NAME>`` (upper case) and a key of
the same name (lower case) in the TOML file named by ``MICROBAKE_CONFIG``; the environment
wins. With nothing set, everything lives under the data directory: SQLite (WAL), blobs on
disk and a filesystem broker, so ``microbake serve`` needs no other server.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from pathlib import Path
from typing import Any

__all__ = ["Settings", "Token", "load_settings"]


@dataclasses.dataclass(frozen=True)
class Token:
    token: str
    scope: str  # "read" or "write" (write includes read)


@dataclasses.dataclass(frozen=True)
class Settings:
    data_dir: Path
    database_url: str
    broker_url: str
    store: str  # "fs" or "s3"
    s3_bucket: str
    s3_endpoint_url: str | None
    s3_prefix: str
    tokens: tuple[Token, ...]
    max_upload_bytes: int
    job_time_limit: int  # seconds: hard limit of one bake
    job_soft_time_limit: int
    heartbeat_seconds: float
    reaper_interval: float
    stale_after: float  # a running job without a heartbeat this long is re-queued
    max_attempts: int
    gc_retention_seconds: int
    gc_interval: float
    worker_concurrency: int
    bake_threads: int
    max_unpacked_bytes: int  # a job's zip members together; a glTF and the files it reads
    max_zip_members: int
    max_image_pixels: int  # per texture, from its header, before decoding
    max_triangles: int  # per omm job, over the primitives baked
    max_job_body_bytes: int  # the JSON body of POST /v1/jobs
    allowed_hosts: tuple[str, ...] = ()  # Host header values served; () = the bound address's defaults
    cors_origins: tuple[str, ...] = ()  # origins granted CORS (and writes without a token)
    upload_read_timeout: float = 60.0  # seconds an upload may go without sending a byte (408)
    max_concurrent_uploads: int = 64  # uploads in progress at once; beyond: 503 with Retry-After
    min_free_bytes: int = 64 << 20  # /readyz is 503 while the data directory's disk has less free

    @property
    def embedded_broker(self) -> bool:
        return self.broker_url.startswith("filesystem://")

    def broker_folder(self) -> Path:
        return self.data_dir / "broker"


def _tokens(value: Any) -> tuple[Token, ...]:
    """``"read:abc,write:def"`` or a TOML list of {token, scope} tables."""
    out = []
    if isinstance(value, str):
        for part in filter(None, (p.strip() for p in value.split(","))):
            scope, _, tok = part.partition(":")
            if scope not in ("read", "write") or not tok:
                raise ValueError(f"MICROBAKE_TOKENS entries are read:TOKEN or write:TOKEN, not {part!r}")
            out.append(Token(tok, scope))
    else:
        for item in value or []:
            if item.get("scope") not in ("read", "write") or not item.get("token"):
                raise ValueError("each [[tokens]] entry needs token = ... and scope = 'read' | 'write'")
            out.append(Token(str(item["token"]), str(item["scope"])))
    return tuple(out)


def _names(value: Any) -> tuple[str, ...]:
    """A comma-separated string or a TOML list, lower-cased, without blanks."""
    items = value.split(",") if isinstance(value, str) else list(value or [])
    return tuple(str(x).strip().lower().rstrip("/") for x in items if str(x).strip())


def load_settings(overrides: dict[str, Any] | None = None, env: dict[str, str] | None = None) -> Settings:
    env = dict(os.environ if env is None else env)
    file: dict[str, Any] = {}
    if env.get("MICROBAKE_CONFIG"):
        with open(env["MICROBAKE_CONFIG"], "rb") as f:
            file = tomllib.load(f)

    def get(name: str, default: Any) -> Any:
        if overrides and name in overrides and overrides[name] is not None:
            return overrides[name]
        key = f"MICROBAKE_{name.upper()}"
        if key in env:
            return env[key]
        return file.get(name, default)

    data_dir = Path(get("data_dir", "./microbake-data")).resolve()
    database_url = get("database_url", f"sqlite:///{data_dir / 'microbake.db'}")
    broker_url = get("broker_url", "filesystem://")
    time_limit = int(get("job_time_limit", 1800))
    tokens_raw = get("tokens", "")
    return Settings(
        data_dir=data_dir,
        database_url=str(database_url),
        broker_url=str(broker_url),
        store=str(get("store", "fs")),
        s3_bucket=str(get("s3_bucket", "microbake")),
        s3_endpoint_url=get("s3_endpoint_url", None) or None,
        s3_prefix=str(get("s3_prefix", "blobs/")),
        tokens=_tokens(tokens_raw),
        max_upload_bytes=int(get("max_upload_bytes", 1 << 30)),
        job_time_limit=time_limit,
        job_soft_time_limit=int(get("job_soft_time_limit", max(1, time_limit - 30))),
        heartbeat_seconds=float(get("heartbeat_seconds", 2.0)),
        reaper_interval=float(get("reaper_interval", 5.0)),
        stale_after=float(get("stale_after", 30.0)),
        max_attempts=int(get("max_attempts", 3)),
        gc_retention_seconds=int(get("gc_retention_seconds", 7 * 24 * 3600)),
        gc_interval=float(get("gc_interval", 3600.0)),
        worker_concurrency=int(get("worker_concurrency", 1)),
        bake_threads=int(get("bake_threads", 1)),
        allowed_hosts=_names(get("allowed_hosts", "")),
        cors_origins=_names(get("cors_origins", "")),
        upload_read_timeout=float(get("upload_read_timeout", 60.0)),
        max_concurrent_uploads=int(get("max_concurrent_uploads", 64)),
        min_free_bytes=int(get("min_free_bytes", 64 << 20)),
        max_unpacked_bytes=int(get("max_unpacked_bytes", 1 << 31)),
        max_zip_members=int(get("max_zip_members", 10_000)),
        max_image_pixels=int(get("max_image_pixels", 1 << 28)),
        max_triangles=int(get("max_triangles", 1 << 24)),
        max_job_body_bytes=int(get("max_job_body_bytes", 1 << 20)),
    )
