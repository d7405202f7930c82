"""Content-addressed blobs: SHA-256 names, atomic writes, verified reads.

Filesystem backend (default): ``<data>/blobs/ab/cdef...``, written to a temporary file in
the same folder, fsynced and renamed. S3 backend (boto3, any S3-compatible endpoint):
objects ``<prefix><sha256>``. Both hash while they write (``put_stream``), so a client's
upload is never held whole in memory, and both check the hash when reading.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import time
from collections.abc import AsyncIterator, Iterable, Iterator
from pathlib import Path
from typing import IO, Any, Protocol

from microbake.api.contract import is_sha256
from microbake.files import AtomicFile, atomic_write, move_into_place

__all__ = ["BlobStore", "FileStore", "IntegrityError", "S3Store", "TooLarge", "is_disk_full", "make_store", "verified"]

CHUNK = 1 << 20
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})


def is_disk_full(e: BaseException) -> bool:
    """A full disk or quota: an OSError ENOSPC/EDQUOT, or the database saying so (SQLite
    "database or disk is full", PostgreSQL SQLSTATE 53100 disk_full)."""
    if isinstance(e, OSError):
        return e.errno in DISK_FULL_ERRNOS
    orig = getattr(e, "orig", None)
    if orig is not None and getattr(orig, "sqlstate", None) == "53100":
        return True
    text = str(e).lower()
    return type(e).__name__ == "OperationalError" and ("disk is full" in text or "no space left" in text)


class IntegrityError(RuntimeError):
    """A stored blob no longer matches its name."""


def verified(sha256: str, chunks: Iterable[bytes]) -> Iterator[bytes]:
    """``chunks`` passed on while they are hashed: the one check that a blob's bytes still
    match its name (IntegrityError after the last chunk when they do not)."""
    h = hashlib.sha256()
    for chunk in chunks:
        h.update(chunk)
        yield chunk
    if h.hexdigest() != sha256:
        raise IntegrityError(f"blob {sha256} is corrupt")


class TooLarge(ValueError):
    def __init__(self, limit: int) -> None:
        super().__init__(f"upload exceeds the limit of {limit} bytes")
        self.limit = limit


class BlobStore(Protocol):
    def exists(self, sha256: str) -> bool: ...
    def put_file(self, path: Path, sha256: str) -> None: ...
    def put_bytes(self, data: bytes) -> str: ...
    def open_chunks(self, sha256: str) -> Iterator[bytes]: ...
    def get_bytes(self, sha256: str) -> bytes: ...
    def size(self, sha256: str) -> int: ...
    def delete(self, sha256: str) -> None: ...
    def list(self) -> Iterator[tuple[str, float]]: ...
    def ping(self) -> None: ...


class Spool:
    """An upload on its way into a temporary file under ``folder``, hashed as it is written:
    ``write`` raises TooLarge past ``limit`` bytes; ``finish()`` fsyncs and returns
    ``(path, sha256, size)``; ``abort()`` removes the file."""

    def __init__(self, folder: Path, limit: int) -> None:
        self._file = AtomicFile(folder, "upload")
        self.path, self.limit, self.size = self._file.path, limit, 0
        self._hash = hashlib.sha256()

    def write(self, data: bytes | memoryview) -> None:
        self.size += len(data)
        if self.size > self.limit:
            raise TooLarge(self.limit)
        self._hash.update(data)
        self._file.write(data)

    def finish(self) -> tuple[Path, str, int]:
        return self._file.close(), self._hash.hexdigest(), self.size

    def abort(self) -> None:
        self._file.abort()


async def spool(chunks: AsyncIterator[bytes], folder: Path, limit: int) -> tuple[Path, str, int]:
    """Streams an upload into a temporary file while hashing it: (path, sha256, size). The
    fsync at the end runs off the event loop."""
    from starlette.concurrency import run_in_threadpool

    s = Spool(folder, limit)
    try:
        async for chunk in chunks:
            s.write(chunk)
        return await run_in_threadpool(s.finish)
    except BaseException:
        s.abort()
        raise


def _check(sha256: str) -> None:
    if not is_sha256(sha256):
        raise ValueError(f"not a SHA-256 hex digest: {sha256!r}")


class FileStore:
    def __init__(self, root: Path) -> None:
        self.root = root
        self.tmp = root / ".tmp"
        self.tmp.mkdir(parents=True, exist_ok=True)

    def path(self, sha256: str) -> Path:
        _check(sha256)
        return self.root / sha256[:2] / sha256[2:]

    def exists(self, sha256: str) -> bool:
        return self.path(sha256).is_file()

    def put_file(self, path: Path, sha256: str) -> None:
        """Moves an already-hashed, fsynced temporary file into place (atomic rename)."""
        dst = self.path(sha256)
        if dst.is_file():
            path.unlink(missing_ok=True)
            _touch(dst)
            return
        dst.parent.mkdir(parents=True, exist_ok=True)
        move_into_place(path, dst)

    def put_bytes(self, data: bytes) -> str:
        sha = hashlib.sha256(data).hexdigest()
        if self.exists(sha):
            _touch(self.path(sha))
            return sha
        atomic_write(self.path(sha), data, tmp_dir=self.tmp)  # no temporary file in a blob folder
        return sha

    def open_chunks(self, sha256: str) -> Iterator[bytes]:
        """The bytes in chunks; the hash is checked as they go (IntegrityError at the end)."""
        with open(self.path(sha256), "rb") as f:
            yield from verified(sha256, iter(lambda: f.read(CHUNK), b""))

    def get_bytes(self, sha256: str) -> bytes:
        return b"".join(self.open_chunks(sha256))

    def size(self, sha256: str) -> int:
        return self.path(sha256).stat().st_size

    def delete(self, sha256: str) -> None:
        self.path(sha256).unlink(missing_ok=True)

    def list(self) -> Iterator[tuple[str, float]]:
        for d in self.root.iterdir():
            if len(d.name) != 2 or not d.is_dir():
                continue
            for f in d.iterdir():
                yield d.name + f.name, f.stat().st_mtime

    def ping(self) -> None:
        probe = self.tmp / f"probe-{os.getpid()}"
        try:
            probe.write_bytes(b"ok")
        finally:  # a full disk fails the write after the file exists
            probe.unlink(missing_ok=True)


def _touch(path: Path) -> None:
    """Stored again: the blob is as young as its newest use (garbage collection's age check)."""
    with contextlib.suppress(FileNotFoundError):  # collected in between: the record check sees it
        os.utime(path)


class S3Store:
    """Any S3-compatible service; uploads go through a local temporary file (hashed first)."""

    def __init__(self, bucket: str, *, endpoint_url: str | None, prefix: str, tmp: Path, client: Any = None) -> None:
        import boto3

        self.bucket, self.prefix, self.tmp = bucket, prefix, tmp
        self.tmp.mkdir(parents=True, exist_ok=True)
        self.s3 = client or boto3.client("s3", endpoint_url=endpoint_url)

    def key(self, sha256: str) -> str:
        _check(sha256)
        return f"{self.prefix}{sha256}"

    def exists(self, sha256: str) -> bool:
        from botocore.exceptions import ClientError

        try:
            self.s3.head_object(Bucket=self.bucket, Key=self.key(sha256))
            return True
        except ClientError as e:
            if e.response.get("Error", {}).get("Code") in ("404", "NoSuchKey", "NotFound"):
                return False
            raise

    def put_file(self, path: Path, sha256: str) -> None:
        try:
            if self.exists(sha256):
                self._touch(sha256)
            else:
                with open(path, "rb") as f:
                    self.s3.upload_fileobj(f, self.bucket, self.key(sha256))
        finally:
            path.unlink(missing_ok=True)

    def put_bytes(self, data: bytes) -> str:
        sha = hashlib.sha256(data).hexdigest()
        if self.exists(sha):
            self._touch(sha)
        else:
            self.s3.put_object(Bucket=self.bucket, Key=self.key(sha), Body=data)
        return sha

    def _touch(self, sha256: str) -> None:
        """Stored again: a copy onto itself renews LastModified (garbage collection's age check)."""
        key = self.key(sha256)
        self.s3.copy_object(
            Bucket=self.bucket,
            Key=key,
            CopySource={"Bucket": self.bucket, "Key": key},
            Metadata={"stored": str(int(time.time()))},
            MetadataDirective="REPLACE",
        )

    def open_chunks(self, sha256: str) -> Iterator[bytes]:
        body = self.s3.get_object(Bucket=self.bucket, Key=self.key(sha256))["Body"]
        yield from verified(sha256, body.iter_chunks(CHUNK))

    def get_bytes(self, sha256: str) -> bytes:
        return b"".join(self.open_chunks(sha256))

    def size(self, sha256: str) -> int:
        return int(self.s3.head_object(Bucket=self.bucket, Key=self.key(sha256))["ContentLength"])

    def delete(self, sha256: str) -> None:
        self.s3.delete_object(Bucket=self.bucket, Key=self.key(sha256))

    def list(self) -> Iterator[tuple[str, float]]:
        for page in self.s3.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=self.prefix):
            for obj in page.get("Contents", []):
                yield obj["Key"][len(self.prefix) :], obj["LastModified"].timestamp()

    def ping(self) -> None:
        self.s3.head_bucket(Bucket=self.bucket)


def make_store(settings: Any) -> BlobStore:
    if settings.store == "s3":
        return S3Store(
            settings.s3_bucket,
            endpoint_url=settings.s3_endpoint_url,
            prefix=settings.s3_prefix,
            tmp=settings.data_dir / "tmp",
        )
    if settings.store != "fs":
        raise ValueError(f"MICROBAKE_STORE is fs or s3, not {settings.store!r}")
    return FileStore(settings.data_dir / "blobs")


def copy_to(store: BlobStore, sha256: str, dst: IO[bytes]) -> None:
    for chunk in store.open_chunks(sha256):
        dst.write(chunk)


def age(mtime: float) -> float:
    return time.time() - mtime
