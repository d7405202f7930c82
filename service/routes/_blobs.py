"""What the asset and artifact routes share: digest checks, record lookups, blob downloads
(GET and HEAD, ``ETag`` / ``If-None-Match``, single byte ranges)."""

from __future__ import annotations

import re
from typing import Any, TypeVar

from fastapi import Request, Response
from fastapi.responses import StreamingResponse

from microbake.api.contract import is_sha256
from microbake.service.db import Database
from microbake.service.problems import ApiError, content_disposition
from microbake.service.store import BlobStore

_RANGE = re.compile(r"^[ \t]*([0-9]*)[ \t]*-[ \t]*([0-9]*)[ \t]*$")
_HUGE = 10**18  # any position of more digits is past every blob (and int() stays cheap)
Row = TypeVar("Row")

# The conditional and range headers of a download, for the OpenAPI document.
DOWNLOAD_PARAMETERS: list[dict[str, Any]] = [
    {
        "name": "Range",
        "in": "header",
        "required": False,
        "schema": {"type": "string", "examples": ["bytes=1048576-"]},
        "description": "One byte range (`bytes=first-last`, `bytes=first-`, `bytes=-suffix`): 206 with "
        "Content-Range; a range past the end is 416. Several ranges, another unit or a malformed value: "
        "the whole blob (200).",
    },
    {
        "name": "If-Range",
        "in": "header",
        "required": False,
        "schema": {"type": "string"},
        "description": "Serve the range only if the blob is still this ETag (else the whole blob).",
    },
    {
        "name": "If-None-Match",
        "in": "header",
        "required": False,
        "schema": {"type": "string"},
        "description": 'ETags the client holds (`"<sha256>"`, or `*`): 304 without a body when one matches.',
    },
]
_HEADERS = {
    "ETag": {
        "description": 'The strong entity tag: the SHA-256 of the bytes, quoted ("<sha256>")',
        "schema": {"type": "string"},
    },
    "Accept-Ranges": {"description": "bytes", "schema": {"type": "string"}},
    "Content-Length": {"description": "The bytes in this answer", "schema": {"type": "integer"}},
}


def download_responses(what: str, *, head: bool = False) -> dict[int | str, dict[str, Any]]:
    """The OpenAPI responses of a GET (or, ``head``, a HEAD: no bodies) of a blob."""
    body = {} if head else {"content": {"*/*": {"schema": {"type": "string", "format": "binary"}}}}
    return {
        200: {"description": f"The {what}'s bytes (its media type)", **body, "headers": _HEADERS},
        206: {
            "description": "The requested byte range (Content-Range: bytes first-last/size)",
            **body,
            "headers": {**_HEADERS, "Content-Range": {"schema": {"type": "string"}}},
        },
        304: {"description": "If-None-Match matched the ETag: no body", "headers": {"ETag": _HEADERS["ETag"]}},
        404: {"description": f"No such {what}"},
        416: {
            "description": "The range starts past the end (Content-Range: bytes */size)",
            "headers": {"Content-Range": {"schema": {"type": "string"}}},
        },
    }


def lookup(db: Database, model: type[Row], sha256: str, missing: str) -> Row:
    """The record named by ``sha256`` (422 for a malformed digest, 404 with ``missing``)."""
    if not is_sha256(sha256):
        raise ApiError(422, f"{sha256!r} is not a SHA-256 hex digest (64 lowercase hex digits)")
    with db.session() as s:
        row: Row | None = s.get(model, sha256)
    if row is None:
        raise ApiError(404, missing)
    return row


def blob_response(request: Request, store: BlobStore, sha256: str, media_type: str, size: int, name: str) -> Response:
    """The blob, or the byte range asked for, streamed from the store (a whole blob's hash is
    checked as it goes); no body for HEAD; 304 when ``If-None-Match`` holds the ETag."""
    etag = f'"{sha256}"'
    headers: dict[str, str] = {
        "ETag": etag,
        "Accept-Ranges": "bytes",
        "Cache-Control": "private, max-age=31536000, immutable",  # content-addressed: never changes
        "Content-Disposition": content_disposition(name),
    }
    if _none_match(request.headers.get("if-none-match"), etag):
        return Response(status_code=304, headers={k: headers[k] for k in ("ETag", "Cache-Control")})
    span = None
    if_range = request.headers.get("if-range")
    if if_range is None or if_range.strip() == etag:  # weak tags and dates never match (RFC 9110 13.1.5)
        span = byte_range(request.headers.get("range"), size)
    if span is None:
        status, length = 200, size
    else:
        start, stop = span
        status, length = 206, stop - start
        headers["Content-Range"] = f"bytes {start}-{stop - 1}/{size}"
    headers["Content-Length"] = str(length)
    if request.method == "HEAD":
        return Response(status_code=status, media_type=media_type, headers=headers)
    chunks = store.open_chunks(sha256) if span is None else store.open_range(sha256, *span)
    return StreamingResponse(chunks, status_code=status, media_type=media_type, headers=headers)


def _none_match(header: str | None, etag: str) -> bool:
    """``If-None-Match`` names ``etag`` (weak comparison) or is ``*``."""
    if header is None:
        return False
    tags = [t.strip() for t in header.split(",")]
    return any(t == "*" or t.removeprefix("W/") == etag for t in tags)


def byte_range(header: str | None, size: int) -> tuple[int, int] | None:
    """``(start, stop)`` of the one range a ``Range`` header asks for, None to send the
    whole blob (no header, another unit, several ranges or a malformed one: RFC 9110 lets a
    server ignore those), or a 416 problem when the range selects no byte (it starts past
    the end, ``bytes=-0``, any range of an empty blob)."""
    if header is None:
        return None
    unit, _, spec = header.partition("=")
    if unit.strip().lower() != "bytes" or "," in spec:
        return None
    m = _RANGE.match(spec)
    if m is None or (not m[1] and not m[2]):
        return None
    first, last = _position(m[1]), _position(m[2])
    if first is None:  # a suffix: the last ``last`` bytes
        assert last is not None
        if last == 0 or size == 0:
            raise _unsatisfiable(header, size)
        return max(0, size - last), size
    if last is not None and last < first:
        return None  # malformed: ignored
    if first >= size:
        raise _unsatisfiable(header, size)
    return first, size if last is None else min(last + 1, size)


def _position(digits: str) -> int | None:
    if not digits:
        return None
    return int(digits) if len(digits) <= 18 else _HUGE


def _unsatisfiable(header: str, size: int) -> ApiError:
    where = f"ask for a range within bytes=0-{size - 1}" if size else "it has no byte to send"
    return ApiError(
        416,
        f"the range {header[:100]!r} selects none of the blob's {size} bytes; {where}",
        headers={"Content-Range": f"bytes */{size}"},
        size=size,
    )
