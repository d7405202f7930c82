"""The content-addressed store (filesystem and S3 against a real moto server), garbage
collection, and the migrations on SQLite and PostgreSQL."""

from __future__ import annotations

import asyncio
import datetime as dt
import hashlib
import os
import socket
import time
from pathlib import Path

import pytest

from microbake.service import gc
from microbake.service.db import Artifact, Asset, Database, Job, utcnow
from microbake.service.store import FileStore, IntegrityError, S3Store, TooLarge, spool


async def _chunks(data: bytes, size: int = 7):
    for i in range(0, len(data), size):
        yield data[i : i + size]


def test_spool_hashes_while_streaming_and_enforces_the_limit(tmp_path: Path) -> None:
    data = os.urandom(1000)
    path, sha, size = asyncio.run(spool(_chunks(data), tmp_path, limit=1000))
    assert sha == hashlib.sha256(data).hexdigest() and size == 1000 and path.read_bytes() == data
    with pytest.raises(TooLarge):
        asyncio.run(spool(_chunks(data), tmp_path, limit=999))
    assert [p for p in tmp_path.iterdir() if p != path] == []  # the partial file is gone


def test_file_store_is_atomic_and_verified(tmp_path: Path) -> None:
    st = FileStore(tmp_path / "blobs")
    sha = st.put_bytes(b"hello")
    assert sha == hashlib.sha256(b"hello").hexdigest() and st.exists(sha) and st.get_bytes(sha) == b"hello"
    assert st.put_bytes(b"hello") == sha and [s for s, _ in st.list()] == [sha]
    assert not any((tmp_path / "blobs" / ".tmp").iterdir())
    st.path(sha).write_bytes(b"HELLO")  # bit rot
    with pytest.raises(IntegrityError):
        st.get_bytes(sha)
    with pytest.raises(IntegrityError):
        b"".join(st.open_chunks(sha))
    with pytest.raises(ValueError):
        st.path("../../etc/passwd")


def test_s3_store_against_moto(tmp_path: Path, moto_url: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import boto3

    for k, v in {
        "AWS_ACCESS_KEY_ID": "test",
        "AWS_SECRET_ACCESS_KEY": "test",
        "AWS_DEFAULT_REGION": "us-east-1",
    }.items():
        monkeypatch.setenv(k, v)
    boto3.client("s3", endpoint_url=moto_url).create_bucket(Bucket="microbake-test")
    st = S3Store("microbake-test", endpoint_url=moto_url, prefix="blobs/", tmp=tmp_path / "tmp")
    st.ping()
    data = os.urandom(3 * 1024 * 1024 + 5)
    path, sha, _ = asyncio.run(spool(_chunks(data, 65536), tmp_path / "tmp", limit=1 << 30))
    st.put_file(path, sha)
    assert not path.exists() and st.exists(sha) and st.size(sha) == len(data)
    assert b"".join(st.open_chunks(sha)) == data
    assert [s for s, _ in st.list()] == [sha]
    st.s3.put_object(Bucket="microbake-test", Key=f"blobs/{sha}", Body=b"tampered")
    with pytest.raises(IntegrityError):
        st.get_bytes(sha)
    st.delete(sha)
    assert not st.exists(sha)
    again = st.put_bytes(b"stored twice")
    first = st.s3.head_object(Bucket="microbake-test", Key=f"blobs/{again}")["Metadata"]
    assert st.put_bytes(b"stored twice") == again and st.get_bytes(again) == b"stored twice"
    assert st.s3.head_object(Bucket="microbake-test", Key=f"blobs/{again}")["Metadata"] != first  # renewed


def test_gc_removes_only_unreferenced_old_blobs(tmp_path: Path) -> None:
    db = Database(f"sqlite:///{tmp_path / 'm.db'}")
    db.migrate()
    st = FileStore(tmp_path / "blobs")
    keep_asset, old_asset, orphan, art = (st.put_bytes(x) for x in (b"in-use", b"old upload", b"orphan", b"artifact"))
    long_ago = utcnow() - dt.timedelta(days=30)
    with db.session() as s:
        s.add(Asset(sha256=keep_asset, size=6, media_type="x", filename="a", last_used_at=long_ago))
        s.add(Asset(sha256=old_asset, size=10, media_type="x", filename="b", last_used_at=long_ago))
        s.add(
            Job(
                id="j1",
                kind="validate",
                status="succeeded",
                inputs={"bary": keep_asset},
                params={},
                cache_key="k",
                progress=1,
                stage="done",
                attempts=1,
                finished_at=utcnow(),
            )
        )
        s.flush()
        s.add(Artifact(sha256=art, size=8, media_type="x", name="o", job_id="j1"))
    old = time.time() - 40 * 86400
    for sha in (keep_asset, old_asset, orphan, art):
        os.utime(st.path(sha), (old, old))
    fresh = st.put_bytes(b"just written, no record yet")
    report = gc.collect(db, st, retention_seconds=7 * 86400)
    assert report == {"jobs_removed": 0, "assets_removed": 1, "blobs_removed": 2}
    assert st.exists(keep_asset) and st.exists(art) and st.exists(fresh)
    assert not st.exists(old_asset) and not st.exists(orphan)


def _postgres_url() -> str | None:
    try:
        socket.create_connection(("127.0.0.1", 5432), timeout=0.5).close()
    except OSError:
        return None
    return "postgresql+psycopg://postgres@127.0.0.1:5432/test"


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_migrations_and_models(tmp_path: Path, backend: str) -> None:
    url = f"sqlite:///{tmp_path / 'm.db'}" if backend == "sqlite" else _postgres_url()
    if url is None:
        pytest.skip("no PostgreSQL on 127.0.0.1:5432 on this machine")
    db = Database(url)
    if backend == "postgresql":
        from sqlalchemy import text

        with db.engine.begin() as c:
            c.execute(text("DROP TABLE IF EXISTS retired_counters, artifacts, jobs, assets, alembic_version CASCADE"))
    db.migrate("0001")  # the first schema, with a job that succeeded before durations were stored
    import datetime as dt

    from sqlalchemy import text

    t0 = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
    with db.engine.begin() as c:
        c.execute(
            text(
                "INSERT INTO jobs (id, kind, status, inputs, params, cache_key, progress, stage, attempts,"
                " created_at, started_at, finished_at) VALUES ('j1', 'omm', 'succeeded', '{}', '{}', 'k', 1, 'done', 1,"
                " :t0, :t0, :t1)"
            ),
            {"t0": t0, "t1": t0 + dt.timedelta(seconds=2.5)},
        )
    db.migrate()
    db.migrate()  # idempotent
    with db.session() as s:
        assert s.get(Job, "j1").duration_seconds == pytest.approx(2.5)  # backfilled by 0002
        s.add(Asset(sha256="a" * 64, size=5_000_000_000, media_type="x", filename="big"))
    with db.session() as s:
        assert s.get(Asset, "a" * 64).size == 5_000_000_000
    db.ping()


def test_reaper_resends_lost_messages_and_requeues_silent_workers(tmp_path: Path) -> None:
    from microbake.service.config import Settings
    from microbake.service.reaper import reap

    settings = Settings(data_dir=tmp_path, stale_after=5, max_attempts=2)
    db = Database(settings.database_url)
    db.migrate()
    old, now = utcnow() - dt.timedelta(seconds=60), utcnow()
    base = {"kind": "validate", "inputs": {}, "params": {}, "cache_key": "k", "progress": 0, "stage": "s"}
    with db.session() as s:
        s.add(Job(id="lost", status="queued", attempts=0, heartbeat_at=old, **base))
        s.add(Job(id="waiting", status="queued", attempts=0, heartbeat_at=now, **base))
        s.add(Job(id="silent", status="running", attempts=1, heartbeat_at=old, worker="w:1", **base))
        s.add(Job(id="alive", status="running", attempts=1, heartbeat_at=now, worker="w:2", **base))
        s.add(Job(id="hopeless", status="running", attempts=2, heartbeat_at=old, worker="w:3", **base))
    sent: list[str] = []
    assert reap(settings, db, sent.append, queue_depth=lambda: 3) == ["silent"]  # the broker still holds messages
    assert sent == ["silent"]
    with db.session() as s:
        assert s.get(Job, "silent").status == "queued" and s.get(Job, "alive").status == "running"
        assert s.get(Job, "hopeless").status == "failed" and "gave" not in s.get(Job, "hopeless").error["detail"]
        s.get(Job, "silent").heartbeat_at = old
    sent.clear()
    assert sorted(reap(settings, db, sent.append, queue_depth=lambda: 0)) == ["lost", "silent"]
    assert sorted(sent) == ["lost", "silent"]
    with db.session() as s:
        assert "lost its message" in s.get(Job, "lost").stage and s.get(Job, "waiting").stage == "s"


def _metric_values(db: Database) -> dict[str, float]:
    from prometheus_client import generate_latest

    from microbake.service.metrics import ServiceMetrics

    text = generate_latest(ServiceMetrics(db).registry).decode()
    return {ln.rsplit(" ", 1)[0]: float(ln.rsplit(" ", 1)[1]) for ln in text.splitlines() if not ln.startswith("#")}


def test_counters_never_go_down_when_gc_deletes_jobs(tmp_path: Path) -> None:
    db = Database(f"sqlite:///{tmp_path / 'm.db'}")
    db.migrate()
    st = FileStore(tmp_path / "blobs")
    long_ago, now = utcnow() - dt.timedelta(days=30), utcnow()
    base = {"kind": "omm", "status": "succeeded", "inputs": {}, "params": {}, "cache_key": "k", "progress": 1}
    with db.session() as s:
        s.add(Job(id="old", **base, stage="done", attempts=1, finished_at=long_ago, duration_seconds=0.3,
                  bake_seconds=2.0, micro_triangles=1000))  # fmt: skip
        s.add(Job(id="new", **base, stage="done", attempts=1, finished_at=now, duration_seconds=7.0,
                  bake_seconds=5.0, micro_triangles=24))  # fmt: skip
    before = _metric_values(db)
    assert before['microbake_bake_seconds_total{kind="omm"}'] == 7.0
    assert before["microbake_job_duration_seconds_count"] == 2.0
    assert gc.collect(db, st, retention_seconds=7 * 86400)["jobs_removed"] == 1
    after = _metric_values(db)
    assert after['microbake_jobs{state="succeeded"}'] == 1.0  # the gauge follows the table
    counters = [k for k in before if "_total" in k or k.startswith("microbake_job_duration_seconds")]
    assert counters and {k: after[k] for k in counters} == {k: before[k] for k in counters}
    with db.session() as s:  # a later GC of the other job adds to the retired part
        s.get(Job, "new").finished_at = long_ago
    gc.collect(db, st, retention_seconds=7 * 86400)
    assert {k: _metric_values(db)[k] for k in counters} == {k: before[k] for k in counters}


def test_gc_keeps_an_output_a_newer_job_still_lists(tmp_path: Path) -> None:
    """Two jobs with the same output: one artifact row, owned by the first. When GC deletes
    the older job, the newer one's manifest must stay downloadable."""
    db = Database(f"sqlite:///{tmp_path / 'm.db'}")
    db.migrate()
    st = FileStore(tmp_path / "blobs")
    shared = st.put_bytes(b"the same output")
    long_ago = utcnow() - dt.timedelta(days=30)
    manifest = [{"name": "o.json", "sha256": shared, "size": 15, "media_type": "application/json"}]
    base = {"kind": "validate", "status": "succeeded", "inputs": {}, "params": {}, "progress": 1, "stage": "done"}
    with db.session() as s:
        s.add(Job(id="older", cache_key="k1", attempts=1, finished_at=long_ago, manifest=manifest, **base))
        s.add(Job(id="newer", cache_key="k2", attempts=1, finished_at=utcnow(), manifest=manifest, **base))
        s.flush()
        s.add(Artifact(sha256=shared, size=15, media_type="application/json", name="o.json", job_id="older"))
    old = time.time() - 40 * 86400
    os.utime(st.path(shared), (old, old))  # the newer job stored identical bytes: the file kept its date
    report = gc.collect(db, st, retention_seconds=7 * 86400)
    assert report["jobs_removed"] == 1 and report["blobs_removed"] == 0
    with db.session() as s:
        row = s.get(Artifact, shared)
        assert row is not None and row.job_id == "newer" and s.get(Job, "older") is None
    assert st.get_bytes(shared) == b"the same output"
    # storing identical bytes again renews the blob's date, so a run in between cannot lose it
    os.utime(st.path(shared), (old, old))
    assert st.put_bytes(b"the same output") == shared and time.time() - st.path(shared).stat().st_mtime < 86400
