"""POST /v1/assets (multipart or raw body), GET/HEAD /v1/assets/{sha256}."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from pathlib import Path, PurePosixPath
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi.responses import StreamingResponse

from microbake.api.contract import media_type_for
from microbake.api.models import Asset
from microbake.service.auth import require
from microbake.service.db import Asset as AssetRow
from microbake.service.db import Database, utcnow
from microbake.service.deps import DbDep, Services, ServicesDep, StoreDep
from microbake.service.problems import ApiError
from microbake.service.routes._blobs import blob_response, lookup
from microbake.service.store import BlobStore, Spool, TooLarge, is_disk_full, spool

router = APIRouter(prefix="/v1/assets", tags=["assets"])


def _record(a: AssetRow) -> Asset:
    return Asset(sha256=a.sha256, size=a.size, media_type=a.media_type, filename=a.filename)


_MAX_NAME = 512  # characters: assets.filename is a String(512)


def clean_filename(name: str) -> str:
    """The stored file name: the last path component; 422 when no database could store it
    (PostgreSQL holds no NUL in text) or it is longer than the column."""
    base = PurePosixPath(name.replace("\\", "/")).name or "upload.bin"
    if any(ord(c) < 32 or ord(c) == 127 for c in base):
        raise ApiError(422, f"the file name {base!r} has a control character (NUL, newline...); rename the file")
    if len(base) > _MAX_NAME:
        raise ApiError(422, f"the file name is {len(base)} characters long; the limit is {_MAX_NAME}")
    return base


async def _body(request: Request, timeout: float) -> AsyncIterator[bytes]:
    """The request body's chunks, as ``request.stream()``, but a pause longer than ``timeout``
    seconds between two chunks is a 408 (``Connection: close``): a client trickling its body
    cannot hold a spool file and a connection for ever."""
    from starlette.requests import ClientDisconnect

    while True:
        try:
            async with asyncio.timeout(timeout):
                message = await request.receive()
        except TimeoutError:
            raise ApiError(
                408,
                f"the upload sent nothing for {timeout:g} s (MICROBAKE_UPLOAD_READ_TIMEOUT); "
                "send the body without pauses",
                title="Request timeout",
                headers={"Connection": "close"},
            ) from None
        if message["type"] == "http.disconnect":
            raise ClientDisconnect()
        if message.get("body"):
            yield message["body"]
        if not message.get("more_body", False):
            return


def _disk_full(e: BaseException) -> ApiError:
    return ApiError(
        507,
        f"the server's disk is full ({e}); nothing was stored: free space on the server, then upload again",
        title="Insufficient storage",
    )


_MAX_PART_HEADERS = 16 * 1024  # bytes of headers per part
_MAX_FIELDS = 1024 * 1024  # bytes of non-file parts in all


async def _multipart_upload(
    request: Request, folder: Path, limit: int, timeout: float
) -> tuple[Path, str, int, str | None]:
    """The first file part of a multipart body, streamed straight into a Spool as it arrives
    (python-multipart's push parser): ``(path, sha256, size, filename)``. Nothing is buffered
    whole, and the size limit holds while the body streams, also without a Content-Length."""
    from python_multipart.exceptions import MultipartParseError
    from python_multipart.multipart import MultipartParser, parse_options_header

    hint = "send -F file=@scene.glb"
    _, opts = parse_options_header(request.headers.get("content-type", ""))
    boundary = opts.get(b"boundary")
    if not boundary:
        raise ApiError(400, f"malformed multipart body (no boundary in its Content-Type); {hint}")
    # parser state: the current header, the current part's headers and whether it is the
    # file, the closing boundary seen, bytes of other fields; `out` holds the file part
    st: dict[str, Any] = {"field": b"", "value": b"", "headers": {}, "header_bytes": 0, "in_file": False}
    st.update(ended=False, filename=None, other=0)
    out: Spool | None = None

    def on_part_begin() -> None:
        st.update(headers={}, header_bytes=0, in_file=False)

    def on_header_field(data: bytes, start: int, end: int) -> None:
        st["field"] += data[start:end]
        _count_header(end - start)

    def on_header_value(data: bytes, start: int, end: int) -> None:
        st["value"] += data[start:end]
        _count_header(end - start)

    def _count_header(n: int) -> None:
        st["header_bytes"] += n
        if st["header_bytes"] > _MAX_PART_HEADERS:
            raise ApiError(400, f"malformed multipart body (a part's headers exceed {_MAX_PART_HEADERS} bytes)")

    def on_header_end() -> None:
        st["headers"][st["field"].decode("latin-1").lower()] = st["value"]
        st["field"], st["value"] = b"", b""

    def on_headers_finished() -> None:
        nonlocal out
        _, disp = parse_options_header(st["headers"].get("content-disposition", b""))
        if b"filename" in disp:
            if out is not None:
                raise ApiError(422, "the multipart body has more than one file part; upload one file per request")
            st["in_file"], st["filename"] = True, disp[b"filename"].decode("utf-8", "replace")
            clean_filename(st["filename"])  # refused before a byte of it is stored
            out = Spool(folder, limit)

    def on_part_data(data: bytes, start: int, end: int) -> None:
        if st["in_file"]:
            assert out is not None
            out.write(memoryview(data)[start:end])
        else:
            st["other"] += end - start
            if st["other"] > _MAX_FIELDS:
                raise ApiError(413, f"the multipart body's other fields exceed {_MAX_FIELDS} bytes")

    def on_end() -> None:
        st["ended"] = True

    parser = MultipartParser(
        boundary,
        {
            "on_part_begin": on_part_begin,
            "on_header_field": on_header_field,
            "on_header_value": on_header_value,
            "on_header_end": on_header_end,
            "on_headers_finished": on_headers_finished,
            "on_part_data": on_part_data,
            "on_end": on_end,
        },
    )
    try:
        async for chunk in _body(request, timeout):
            parser.write(chunk)
        parser.finalize()
        if not st["ended"]:
            raise ApiError(400, f"malformed multipart body (it ends before its closing boundary); {hint}")
        if out is None:
            raise ApiError(422, f"the multipart body has no file part ({hint})")
        from starlette.concurrency import run_in_threadpool

        path, sha, size = await run_in_threadpool(out.finish)  # the fsync: off the event loop
        return path, sha, size, st["filename"]
    except BaseException as e:
        if out is not None:
            out.abort()
        if isinstance(e, (MultipartParseError, ValueError)) and not isinstance(e, TooLarge):
            raise ApiError(400, f"malformed multipart body ({e}); {hint}") from None
        raise


@router.post(
    "",
    operation_id="upload_asset",
    status_code=201,
    response_model=Asset,
    responses={
        200: {"model": Asset, "description": "These bytes were stored already"},
        408: {"description": "The body paused longer than the upload read timeout"},
        413: {"description": "Larger than the configured limit"},
        503: {"description": "Too many uploads in progress (Retry-After)"},
        507: {"description": "The server's disk is full; nothing was stored"},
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
    services: ServicesDep,
    filename: Annotated[str | None, Query(description="File name for a raw body (its suffix tells the kind)")] = None,
) -> Asset:
    """Stores an upload by its SHA-256, hashing while it streams; the same bytes again
    answer 200 with the first record."""
    settings = services.settings
    limit = settings.max_upload_bytes
    length = request.headers.get("content-length")
    if length and length.isdigit() and int(length) > limit + 1024 * 1024:
        raise ApiError(413, f"the upload is {length} bytes; the limit is {limit} (MICROBAKE_MAX_UPLOAD_BYTES)")
    # the event loop runs this: a plain counter is exact
    if services.uploads_in_progress >= settings.max_concurrent_uploads:
        raise ApiError(
            503,
            f"{settings.max_concurrent_uploads} uploads are in progress (MICROBAKE_MAX_CONCURRENT_UPLOADS); "
            "send it again after Retry-After seconds",
            headers={"Retry-After": "5"},
        )
    services.uploads_in_progress += 1
    try:
        return await _upload(request, response, services, filename)
    finally:
        services.uploads_in_progress -= 1


async def _upload(request: Request, response: Response, services: Services, filename: str | None) -> Asset:
    settings, db, store = services.settings, services.db, services.store
    limit, timeout = settings.max_upload_bytes, settings.upload_read_timeout
    ctype = request.headers.get("content-type", "")
    tmp_dir = settings.data_dir / "tmp"
    try:
        if ctype.startswith("multipart/form-data"):
            path, sha, size, part_name = await _multipart_upload(request, tmp_dir, limit, timeout)
            name = filename or part_name or "upload.bin"
        else:
            if not filename:
                raise ApiError(
                    422, "a raw upload needs ?filename=NAME (e.g. scene.glb); or send multipart -F file=@..."
                )
            name = clean_filename(filename)
            path, sha, size = await spool(_body(request, timeout), tmp_dir, limit)
    except TooLarge as e:
        raise ApiError(413, f"{e} (MICROBAKE_MAX_UPLOAD_BYTES)") from None
    except OSError as e:  # the spool file is gone already (Spool.abort)
        if is_disk_full(e):
            raise _disk_full(e) from None
        raise
    try:
        name = clean_filename(name)
    except ApiError:
        path.unlink(missing_ok=True)
        raise
    if size == 0:
        path.unlink(missing_ok=True)
        raise ApiError(422, "the upload is empty")
    from starlette.concurrency import run_in_threadpool

    # the store (S3: network) and the database block: off the event loop, so every other
    # request, /readyz included, goes on meanwhile
    try:
        record, created = await run_in_threadpool(_store_upload, db, store, path, sha, size, name)
    except Exception as e:
        if is_disk_full(e):
            raise _disk_full(e) from None
        raise
    if created:
        response.headers["Location"] = f"/v1/assets/{sha}"
    else:
        response.status_code = 200
    return record


def _store_upload(db: Database, store: BlobStore, path: Path, sha: str, size: int, name: str) -> tuple[Asset, bool]:
    """Stores a spooled upload and its record: (record, created). When the record cannot be
    written (a full disk), a blob this call stored is deleted again: nothing half-stored."""
    from sqlalchemy.exc import IntegrityError as DuplicateRow

    new_blob = False
    try:
        with db.session() as s:
            existing = s.get(AssetRow, sha)
            new_blob = not store.exists(sha)
            # the same bytes again are stored again: that repairs a record that outlived its
            # blob (disk loss, a blob deleted by hand) and renews the blob's date
            store.put_file(path, sha)
            if existing is not None:
                existing.last_used_at = utcnow()
                return _record(existing), False
            row = AssetRow(sha256=sha, size=size, media_type=media_type_for(name), filename=name)
            s.add(row)
    except DuplicateRow:  # the same bytes uploaded at the same moment: the first record wins
        with db.session() as s:
            first = s.get(AssetRow, sha)
            if first is None:
                raise
            return _record(first), False
    except Exception:
        if new_blob:
            try:
                with db.session() as s:
                    recorded = s.get(AssetRow, sha) is not None
            except Exception:
                recorded = False  # no database: no record can name it
            if not recorded:
                store.delete(sha)
        raise
    finally:
        path.unlink(missing_ok=True)
    return _record(row), True


def _lookup(db: Database, sha256: str) -> AssetRow:
    return lookup(db, AssetRow, sha256, f"no asset {sha256}; upload it with POST /v1/assets")


@router.get(
    "/{sha256}",
    operation_id="download_asset",
    dependencies=[Depends(require("read"))],
    response_class=StreamingResponse,
    responses={200: {"content": {"application/octet-stream": {}}}, 404: {"description": "Unknown"}},
)
def download_asset(db: DbDep, store: StoreDep, sha256: str) -> StreamingResponse:
    row = _lookup(db, sha256)
    return blob_response(store, sha256, row.media_type, row.size, row.filename)


@router.head("/{sha256}", operation_id="head_asset", dependencies=[Depends(require("read"))])
def head_asset(db: DbDep, sha256: str) -> Response:
    row = _lookup(db, sha256)
    return Response(media_type=row.media_type, headers={"Content-Length": str(row.size), "ETag": f'"{sha256}"'})
