"""What the asset and artifact routes share: digest checks, record lookups, blob downloads."""

from __future__ import annotations

from typing import Any, TypeVar

from fastapi.responses import StreamingResponse

from microbake.api.contract import is_sha256
from microbake.service.db import Database
from microbake.service.problems import ApiError, content_disposition
from microbake.service.store import BlobStore

Row = TypeVar("Row")


def lookup(db: Database, model: type[Row], sha256: str, missing: str) -> Row:
    """The record named by ``sha256`` (422 for a malformed digest, 404 with ``missing``)."""
    if not is_sha256(sha256):
        raise ApiError(422, f"{sha256!r} is not a SHA-256 hex digest (64 lowercase hex digits)")
    with db.session() as s:
        row: Row | None = s.get(model, sha256)
    if row is None:
        raise ApiError(404, missing)
    return row


def blob_response(store: BlobStore, sha256: str, media_type: str, size: int, name: str) -> StreamingResponse:
    """The blob streamed from the store (its hash is checked as it goes)."""
    headers: dict[str, Any] = {
        "Content-Length": str(size),
        "ETag": f'"{sha256}"',
        "Content-Disposition": content_disposition(name),
    }
    return StreamingResponse(store.open_chunks(sha256), media_type=media_type, headers=headers)
