"""POST /v1/assets (multipart or raw body), GET/HEAD /v1/assets/{sha256}."""

from __future__ import annotations

from collections.abc import AsyncIterator
from pathlib import PurePosixPath
from typing import Annotated

from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi.responses import StreamingResponse

from microbake.api.models import Asset
from microbake.service.auth import require
from microbake.service.db import Asset as AssetRow
from microbake.service.db import utcnow
from microbake.service.problems import ApiError
from microbake.service.routes._blobs import blob_response, lookup
from microbake.service.store import TooLarge, spool
from microbake.worker.pipeline import media_type_for

router = APIRouter(prefix="/v1/assets", tags=["assets"])


def _record(a: AssetRow) -> Asset:
    return Asset(sha256=a.sha256, size=a.size, media_type=a.media_type, filename=a.filename)


async def _multipart_file(request: Request):  # type: ignore[no-untyped-def]
    """The first file part of a multipart body, streamed (python-multipart's parser)."""
    from starlette.formparsers import MultiPartException, MultiPartParser

    parser = MultiPartParser(request.headers, request.stream(), max_files=1, max_fields=10, max_part_size=1024 * 1024)
    try:
        form = await parser.parse()
    except (MultiPartException, ValueError, KeyError) as e:
        raise ApiError(400, f"malformed multipart body ({e}); send -F file=@scene.glb") from None
    for _, value in form.multi_items():
        if hasattr(value, "read"):
            return value
    raise ApiError(422, "the multipart body has no file part (send -F file=@scene.glb)")


@router.post(
    "",
    operation_id="upload_asset",
    status_code=201,
    response_model=Asset,
    responses={
        200: {"model": Asset, "description": "These bytes were stored already"},
        413: {"description": "Larger than the configured limit"},
    },
    dependencies=[Depends(require("write"))],
    openapi_extra={
        "requestBody": {
            "content": {
                "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "properties": {"file": {"type": "string", "format": "binary"}},
                        "required": ["file"],
                    }
                },
            },
            "required": True,
        }
    },
)
async def upload_asset(
    request: Request,
    response: Response,
    filename: Annotated[str | None, Query(description="File name for a raw body (its suffix tells the kind)")] = None,
) -> Asset:
    """Stores an upload by its SHA-256, hashing while it streams; the same bytes again
    answer 200 with the first record."""
    settings, db, store = request.app.state.settings, request.app.state.db, request.app.state.store
    limit = settings.max_upload_bytes
    length = request.headers.get("content-length")
    if length and length.isdigit() and int(length) > limit + 1024 * 1024:
        raise ApiError(413, f"the upload is {length} bytes; the limit is {limit} (MICROBAKE_MAX_UPLOAD_BYTES)")
    ctype = request.headers.get("content-type", "")
    tmp_dir = settings.data_dir / "tmp"
    try:
        if ctype.startswith("multipart/form-data"):
            part = await _multipart_file(request)
            name = filename or part.filename or "upload.bin"

            async def chunks() -> AsyncIterator[bytes]:
                while chunk := await part.read(1 << 20):
                    yield chunk

            path, sha, size = await spool(chunks(), tmp_dir, limit)
        else:
            if not filename:
                raise ApiError(
                    422, "a raw upload needs ?filename=NAME (e.g. scene.glb); or send multipart -F file=@..."
                )
            name = filename
            path, sha, size = await spool(request.stream(), tmp_dir, limit)
    except TooLarge as e:
        raise ApiError(413, f"{e} (MICROBAKE_MAX_UPLOAD_BYTES)") from None
    name = PurePosixPath(name.replace("\\", "/")).name or "upload.bin"
    if size == 0:
        path.unlink(missing_ok=True)
        raise ApiError(422, "the upload is empty")
    with db.session() as s:
        existing = s.get(AssetRow, sha)
        if existing is not None:
            path.unlink(missing_ok=True)
            if not store.exists(sha):  # the record outlived its blob (GC, disk loss): store it again
                raise ApiError(409, "this asset's blob is missing from the store; upload it again later")
            existing.last_used_at = utcnow()
            response.status_code = 200
            return _record(existing)
        store.put_file(path, sha)
        row = AssetRow(sha256=sha, size=size, media_type=media_type_for(name), filename=name)
        s.add(row)
    response.headers["Location"] = f"/v1/assets/{sha}"
    return _record(row)


def _lookup(request: Request, sha256: str) -> AssetRow:
    return lookup(request, AssetRow, sha256, f"no asset {sha256}; upload it with POST /v1/assets")


@router.get(
    "/{sha256}",
    operation_id="download_asset",
    dependencies=[Depends(require("read"))],
    response_class=StreamingResponse,
    responses={200: {"content": {"application/octet-stream": {}}}, 404: {"description": "Unknown"}},
)
def download_asset(request: Request, sha256: str) -> StreamingResponse:
    row = _lookup(request, sha256)
    return blob_response(request, sha256, row.media_type, row.size, row.filename)


@router.head("/{sha256}", operation_id="head_asset", dependencies=[Depends(require("read"))])
def head_asset(request: Request, sha256: str) -> Response:
    row = _lookup(request, sha256)
    return Response(media_type=row.media_type, headers={"Content-Length": str(row.size), "ETag": f'"{sha256}"'})
