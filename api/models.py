"""The wire contract: request and response bodies of the /v1 API (pydantic v2).

Job parameters are validated and normalised here (defaults filled in, unknown keys
rejected), so two requests that mean the same bake have the same normalised params, and
so the same cache key.
"""

from __future__ import annotations

import datetime as dt
import re
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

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


# The API process loads no native code, so the model spells the defaults of omm::BakeOptions
# (its C++ initialisers) and the mode and format names; tests/api/test_omm_options.py checks
# them against the native struct (microbake.omm.DEFAULTS, ADDRESS_MODES) and microbake.dispc1.
ADDRESS_MODES = ("wrap", "mirror", "clamp", "border", "mirror-once")
DISPC1_FORMATS = ("lvl3", "lvl4", "lvl5")
_D: dict[str, Any] = {
    "format": 4,
    "opaque_above": True,
    "border_alpha": 0.0,
    "promotion": "force-opaque",
    "special_indices": True,
    "dedup": True,
}
_MODE = "|".join(re.escape(m) for m in ADDRESS_MODES)


class OmmParams(_Strict):
    """The opacity baker's options: the one place each is spelled. The omm job's params and
    the options of `microbake omm bake` are these fields; the bake options among them
    (those of microbake.omm.OPTIONS, plus address) reach omm::BakeOptions by name, and their
    defaults are its C++ initialisers (None: what the asset file says)."""

    level: int | None = Field(None, ge=0, le=12, description="Subdivision level 0..12 (default 4, unless auto).")
    auto: bool = Field(False, description="Levels from texel density instead of level.")
    texels_per_microtri: float = Field(2.0, gt=0, description="auto: texels per micro-triangle.")
    max_level: int = Field(8, ge=0, le=12, description="auto: the highest level.")
    format: Literal[2, 4] = Field(_D["format"], description="2 (2-state) or 4 (4-state).")
    cutoff: float | None = Field(None, ge=0, le=1, description="Alpha cutoff (default: the material's; OBJ 0.5).")
    compare: Literal["gt", "ge"] | None = Field(
        None, description="Opaque when alpha > (gt) or >= (ge) the cutoff (default: glTF ge, OBJ gt)."
    )
    opaque_above: bool = Field(_D["opaque_above"], description="False: the side below the cutoff is the opaque one.")
    filter: Literal["linear", "nearest"] | None = Field(
        None, description="Texture filter, linear or nearest (default: the sampler's; OBJ linear)."
    )
    address: str | None = Field(
        None,
        pattern=f"^({_MODE})(,({_MODE}))?$",
        description="Address mode, one or u,v: " + ", ".join(ADDRESS_MODES) + " (default: the sampler's; OBJ wrap).",
    )
    border_alpha: float = Field(_D["border_alpha"], ge=0, le=1, description="Alpha outside the image (border).")
    promotion: Literal["force-opaque", "force-transparent", "nearest"] = Field(
        _D["promotion"], description="2-state unknowns: force-opaque, force-transparent or nearest."
    )
    include_blend: bool = Field(False, description="Bake BLEND materials too (cutoff 0.5).")
    mips: int = Field(1, ge=1, le=16, description="A known state holds in mips 0..N-1.")
    max_array_bytes: int | None = Field(None, ge=0, description="Lower levels until the array data fits.")
    special_indices: bool = Field(
        _D["special_indices"], description="Uniform triangles get a special index instead of a block."
    )
    dedup: bool = Field(_D["dedup"], description="Identical UV triangles bake once, identical blocks share an OMM.")

    @field_validator("address")
    @classmethod
    def _one_mode_for_both(cls, value: str | None) -> str | None:
        """ "clamp,clamp" is "clamp": equal params, equal cache keys."""
        if value is None:
            return None
        u, _, v = value.partition(",")  # the pattern admits one or two known modes
        return u if not v or u == v else f"{u},{v}"


class DmmParams(_Strict):
    """The DispC1 compressor's options: the params of a dmm-compress job and the options of
    `microbake dmm compress` (see microbake.dmm.compress_bary)."""

    psnr: float | None = Field(None, gt=0, description="Minimum PSNR per block in dB (default 50).")
    max_error: int | None = Field(None, ge=0, description="Maximum |error| per value instead of a PSNR.")
    formats: str = Field("lvl5,lvl4,lvl3", description="Allowed formats, most compact tried first.")
    lossless_boundary: bool = Field(False, description="Mesh-boundary edges decode exactly (every vertex).")
    strategy: Literal["optimized", "reference"] = Field("optimized", description="Block encoder.")
    mips: bool = Field(False, description="Add packed uncompressed mips (level 2, for triangles of level 4 and 5).")

    @field_validator("formats")
    @classmethod
    def _known_formats(cls, value: str) -> str:
        names = [n.strip().lower() for n in value.split(",")]
        unknown = [n for n in names if n not in DISPC1_FORMATS]
        if unknown or not value.strip():
            raise ValueError(f"unknown DispC1 format {(unknown[0] if unknown else value)!r}: use lvl3, lvl4, lvl5")
        return value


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
