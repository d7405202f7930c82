"""The wire contract: request and response bodies of the /v1 API (pydantic v2).

Job parameters are validated and normalised here (defaults filled in, unknown keys
rejected), so two requests that mean the same bake have the same normalised params, and
so the same cache key.
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from microbake.api.contract import SHA256_PATTERN

__all__ = [
    "Asset",
    "DmmParams",
    "Job",
    "JobCreate",
    "JobKind",
    "JobList",
    "JobStatus",
    "ManifestEntry",
    "OmmParams",
    "Problem",
    "ValidateParams",
    "normalise_params",
]

Sha256 = Annotated[str, Field(pattern=SHA256_PATTERN, examples=["9f2c" + "0" * 60])]
JobKind = Literal["omm", "dmm-compress", "validate"]
JobStatus = Literal["queued", "running", "succeeded", "failed", "canceled"]


class Problem(BaseModel):
    """RFC 9457 problem details."""

    model_config = ConfigDict(extra="allow")
    type: str = "about:blank"
    title: str
    status: int
    detail: str
    instance: str | None = None


class Asset(BaseModel):
    sha256: Sha256
    size: int
    media_type: str
    filename: str
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"sha256": "ab" * 32, "size": 1048576, "media_type": "model/gltf-binary", "filename": "scene.glb"}
            ]
        }
    )


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class OmmParams(_Strict):
    """The opacity baker's options (see `microbake omm bake`)."""

    level: int | None = Field(None, ge=0, le=12, description="Fixed level; default 4 unless auto")
    auto: bool = False
    texels_per_microtri: float = Field(2.0, gt=0)
    max_level: int = Field(8, ge=0, le=12)
    format: Literal[2, 4] = 4
    cutoff: float | None = Field(None, ge=0, le=1)
    compare: Literal["gt", "ge"] | None = None
    filter: Literal["linear", "nearest"] | None = None
    address: Literal["wrap", "mirror", "clamp", "border", "mirror-once"] | None = None
    promotion: Literal["force-opaque", "force-transparent", "nearest"] = "force-opaque"
    include_blend: bool = False
    mips: int = Field(1, ge=1, le=16)
    max_array_bytes: int | None = Field(None, ge=0)
    special_indices: bool = True
    dedup: bool = True


class DmmParams(_Strict):
    """The DispC1 compressor's options (see `microbake dmm compress`)."""

    psnr: float | None = Field(None, gt=0)
    max_error: int | None = Field(None, ge=0)
    formats: str = "lvl5,lvl4,lvl3"
    lossless_boundary: bool = False
    strategy: Literal["optimized", "reference"] = "optimized"
    mips: bool = False  # packed level-2 mips for triangles of level 4 and 5


class ValidateParams(_Strict):
    strict: bool = True


_PARAMS: dict[str, type[_Strict]] = {"omm": OmmParams, "dmm-compress": DmmParams, "validate": ValidateParams}


def normalise_params(kind: str, params: dict[str, Any]) -> dict[str, Any]:
    """Validated params with every default filled in (raises pydantic.ValidationError)."""
    return _PARAMS[kind].model_validate(params).model_dump(mode="json")


class JobCreate(BaseModel):
    """``inputs`` by kind: omm - ``mesh`` (a .glb, a .zip of a glTF folder, a .gltf with
    ``files`` mapping each relative URI to an asset, or an .obj with ``texture``);
    dmm-compress - ``bary`` (and optionally ``mesh``, an OBJ); validate - ``bary``."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {"kind": "omm", "inputs": {"mesh": "ab" * 32}, "params": {"level": 6, "format": 4}},
                {"kind": "validate", "inputs": {"bary": "cd" * 32}, "params": {"strict": True}},
            ]
        },
    )
    kind: JobKind
    inputs: dict[str, Sha256 | dict[str, Sha256]]
    params: dict[str, Any] = Field(default_factory=dict)


class ManifestEntry(BaseModel):
    name: str
    sha256: Sha256
    size: int
    media_type: str


class Job(BaseModel):
    id: str
    kind: JobKind
    status: JobStatus
    cached: bool = False
    progress: float = Field(ge=0, le=1)
    stage: str
    inputs: dict[str, Any]
    params: dict[str, Any]
    attempts: int
    worker: str | None = Field(None, description="host:pid of the worker process running (or last running) it")
    created_at: dt.datetime
    started_at: dt.datetime | None = None
    finished_at: dt.datetime | None = None
    bake_seconds: float | None = Field(None, description="Time the worker spent in the baker or codec")
    manifest: list[ManifestEntry] = Field(default_factory=list)
    stats: dict[str, Any] | None = None
    validation: dict[str, Any] | None = None
    error: Problem | None = None


class JobList(BaseModel):
    items: list[Job]
    next_cursor: str | None = None
    total: int
