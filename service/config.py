"""Configuration (pydantic-settings): environment variables, optionally a TOML file; see
docs/configuration.md.

Every setting has an environment variable ``MICROBAKE_<NAME>`` (upper case) and a key of
the same name (lower case) in the TOML file named by ``MICROBAKE_CONFIG``; the environment
wins, and values given to :func:`load_settings` (command-line flags) win over both. With
nothing set, everything lives under the data directory: SQLite (WAL), blobs on disk and a
filesystem broker, so ``microbake serve`` needs no other server.

This class is the one source of every default, the worker's input limits included
(:class:`microbake.worker.pipeline.InputLimits` reads them from here).
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator
from pydantic_settings import (
    BaseSettings,
    NoDecode,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    TomlConfigSettingsSource,
)

__all__ = ["ConfigError", "Settings", "Token", "default", "load_settings"]

PREFIX = "MICROBAKE_"


@dataclasses.dataclass(frozen=True)
class Token:
    token: str
    scope: str  # "read" or "write" (write includes read)


class ConfigError(ValueError):
    """A setting has a value it cannot take; the message names the variable and why (one line)."""


Names = Annotated[tuple[str, ...], NoDecode]  # a comma-separated string or a TOML list


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix=PREFIX, case_sensitive=False, frozen=True, extra="forbid")

    data_dir: Path = Path("./microbake-data")
    database_url: str = ""  # "": sqlite:///<data_dir>/microbake.db
    broker_url: str = "filesystem://"
    store: Literal["fs", "s3"] = "fs"
    s3_bucket: str = "microbake"
    s3_endpoint_url: str | None = None
    s3_prefix: str = "blobs/"
    tokens: Annotated[tuple[Token, ...], NoDecode] = ()
    max_upload_bytes: int = Field(1 << 30, gt=0)
    job_time_limit: int = Field(1800, gt=0)  # seconds: hard limit of one bake
    job_soft_time_limit: int = Field(0, ge=0)  # 0: job_time_limit - 30 (at least 1)
    heartbeat_seconds: float = Field(2.0, gt=0)
    reaper_interval: float = Field(5.0, gt=0)
    stale_after: float = Field(30.0, gt=0)  # a running job without a heartbeat this long is re-queued
    max_attempts: int = Field(3, ge=1)
    gc_retention_seconds: int = Field(7 * 24 * 3600, ge=0)
    gc_interval: float = Field(3600.0, ge=0)  # 0: a collection every reaper pass
    worker_concurrency: int = Field(1, ge=1)
    bake_threads: int = Field(1, ge=1)
    max_unpacked_bytes: int = Field(1 << 31, gt=0)  # a job's zip members together; a glTF and the files it reads
    max_zip_members: int = Field(10_000, gt=0)
    max_image_pixels: int = Field(1 << 28, gt=0)  # per texture, from its header, before decoding
    max_triangles: int = Field(1 << 24, gt=0)  # per omm job, over the primitives baked
    max_job_body_bytes: int = Field(1 << 20, gt=0)  # the JSON body of POST /v1/jobs
    allowed_hosts: Names = ()  # Host header values served; () = the bound address's defaults
    cors_origins: Names = ()  # origins granted CORS (and writes without a token)
    upload_read_timeout: float = Field(60.0, gt=0)  # seconds an upload may go without sending a byte (408)
    max_concurrent_uploads: int = Field(64, ge=1)  # uploads in progress at once; beyond: 503 with Retry-After
    min_free_bytes: int = Field(64 << 20, ge=0)  # /readyz is 503 while the data directory's disk has less free

    @field_validator("tokens", mode="before")
    @classmethod
    def _tokens(cls, value: Any) -> tuple[Token, ...]:
        """``"read:abc,write:def"`` or a TOML list of {token, scope} tables."""
        out = []
        if isinstance(value, str):
            for part in filter(None, (p.strip() for p in value.split(","))):
                scope, _, tok = part.partition(":")
                if scope not in ("read", "write") or not tok:
                    raise ValueError(f"entries are read:TOKEN or write:TOKEN, not {part!r}")
                out.append(Token(tok, scope))
        else:
            for item in value or []:
                if isinstance(item, Token):
                    out.append(item)
                    continue
                if not isinstance(item, dict) or item.get("scope") not in ("read", "write") or not item.get("token"):
                    raise ValueError("each [[tokens]] entry needs token = ... and scope = 'read' | 'write'")
                out.append(Token(str(item["token"]), str(item["scope"])))
        return tuple(out)

    @field_validator("allowed_hosts", "cors_origins", mode="before")
    @classmethod
    def _names(cls, value: Any) -> tuple[str, ...]:
        """A comma-separated string or a list, lower-cased, without blanks."""
        items = value.split(",") if isinstance(value, str) else list(value or [])
        return tuple(str(x).strip().lower().rstrip("/") for x in items if str(x).strip())

    @field_validator("s3_endpoint_url", mode="before")
    @classmethod
    def _empty_is_none(cls, value: Any) -> Any:
        return value or None

    @model_validator(mode="after")
    def _derived(self) -> Settings:
        """The data directory made absolute; the defaults that follow from other settings."""
        # a frozen model: the derived values are set once, here, before anyone sees it
        data_dir = self.data_dir.resolve()
        object.__setattr__(self, "data_dir", data_dir)
        if not self.database_url:
            object.__setattr__(self, "database_url", f"sqlite:///{data_dir / 'microbake.db'}")
        if not self.job_soft_time_limit:
            object.__setattr__(self, "job_soft_time_limit", max(1, self.job_time_limit - 30))
        return self

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        """Flags, then the environment, then the TOML file ``MICROBAKE_CONFIG`` names."""
        sources = [init_settings, env_settings]
        config = os.environ.get(f"{PREFIX}CONFIG")
        if config:
            sources.append(TomlConfigSettingsSource(settings_cls, toml_file=config))
        return tuple(sources)

    @property
    def embedded_broker(self) -> bool:
        return self.broker_url.startswith("filesystem://")

    def broker_folder(self) -> Path:
        return self.data_dir / "broker"


def default(name: str) -> Any:
    """The default of setting ``name`` (for code that takes a setting as an argument)."""
    return Settings.model_fields[name].default


def load_settings(overrides: dict[str, Any] | None = None) -> Settings:
    """The settings from the environment and ``MICROBAKE_CONFIG``; ``overrides`` (flags) win,
    ``None`` values in it are ignored. Raises :class:`ConfigError` (one line naming the
    variable) for a value a setting cannot take, or a config file that cannot be read."""
    config = os.environ.get(f"{PREFIX}CONFIG")
    if config:
        try:
            with open(config, "rb") as f:
                tomllib.load(f)  # read here first: a missing or broken file is an error, not "no file"
        except OSError as e:
            raise ConfigError(f"{PREFIX}CONFIG: cannot read {config}: {e.strerror or e}") from None
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{PREFIX}CONFIG: {config} is not valid TOML ({e})") from None
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    try:
        return Settings(**given)
    except ValidationError as e:
        raise ConfigError(_one_line(e, config)) from None


def _one_line(e: ValidationError, config: str | None) -> str:
    """Each problem as ``MICROBAKE_NAME: why (got 'value')`` (``name in FILE`` for a value
    from the TOML file); a token's value is never shown."""
    parts = []
    for err in e.errors():
        name = str(err["loc"][0]) if err["loc"] else "settings"
        if err["type"] == "extra_forbidden":
            parts.append(f"{config}: unknown setting {name!r}")
            continue
        env = f"{PREFIX}{name.upper()}"
        where = f"{name} in {config}" if config and env not in os.environ else env
        msg = str(err["msg"]).removeprefix("Value error, ")
        value = err.get("input")
        plain = isinstance(value, str | int | float) and not isinstance(value, bool) and name != "tokens"
        parts.append(f"{where}: {msg}" + (f" (got {value!r})" if plain else ""))
    return "; ".join(parts)
