"""GET /v1/artifacts/{sha256} and its validation and stats."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends
from fastapi.responses import StreamingResponse

from microbake.service.auth import require
from microbake.service.db import Artifact, Database
from microbake.service.deps import DbDep, StoreDep
from microbake.service.problems import ApiError
from microbake.service.routes._blobs import blob_response, lookup

router = APIRouter(prefix="/v1/artifacts", tags=["artifacts"], dependencies=[Depends(require("read"))])


def _lookup(db: Database, sha256: str) -> Artifact:
    return lookup(db, Artifact, sha256, f"no artifact {sha256}; artifacts are listed in a finished job's manifest")


@router.get(
    "/{sha256}",
    operation_id="download_artifact",
    response_class=StreamingResponse,
    responses={200: {"content": {"application/octet-stream": {}}}, 404: {"description": "Unknown"}},
)
def download_artifact(db: DbDep, store: StoreDep, sha256: str) -> StreamingResponse:
    row = _lookup(db, sha256)
    return blob_response(store, sha256, row.media_type, row.size, row.name)


@router.get("/{sha256}/validation", operation_id="get_artifact_validation", responses={404: {"description": "Unknown"}})
def artifact_validation(db: DbDep, sha256: str) -> dict[str, Any]:
    row = _lookup(db, sha256)
    if row.validation is None:
        raise ApiError(404, f"artifact {sha256} ({row.name}) has no validation report")
    return {"sha256": sha256, "name": row.name, **row.validation}


@router.get("/{sha256}/stats", operation_id="get_artifact_stats", responses={404: {"description": "Unknown"}})
def artifact_stats(db: DbDep, sha256: str) -> dict[str, Any]:
    row = _lookup(db, sha256)
    if row.stats is None:
        raise ApiError(404, f"artifact {sha256} ({row.name}) has no stats")
    return {"sha256": sha256, "name": row.name, **row.stats}
