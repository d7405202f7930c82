"""Reliability of the embedded service under hostile conditions (issue 11 items 9-11):
slow and too many uploads, a full disk, early errors, work folders of crashed runs, a worker
that dies again and again or consumes nothing. Real processes throughout."""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
import uuid
from pathlib import Path

import httpx

from .conftest import BIN, Service, wait_until

PROBLEM = "application/problem+json"


def _trickle(first: bytes, rest: bytes, go: threading.Event):  # type: ignore[no-untyped-def]
    """A body generator: ``first``, then nothing until ``go`` is set, then ``rest``."""
    yield first
    go.wait(120)
    yield rest


def _post_in_thread(s: Service, body, out: dict, key: str) -> threading.Thread:  # type: ignore[no-untyped-def]
    def run() -> None:
        try:
            with s.client() as c:
                out[key] = c.post("/v1/assets", params={"filename": f"{key}.bin"}, content=body)
        except httpx.HTTPError as e:
            out[key] = e

    t = threading.Thread(target=run)
    t.start()
    return t


def _spool_files(s: Service) -> list[Path]:
    d = s.data / "tmp"
    return list(d.iterdir()) if d.is_dir() else []


def test_a_trickling_upload_gets_408_while_another_upload_succeeds(tmp_path: Path) -> None:
    s = Service(tmp_path, env={"MICROBAKE_UPLOAD_READ_TIMEOUT": "1"})
    try:
        go, out = threading.Event(), {}
        slow = _post_in_thread(s, _trickle(b"a" * 1000, b"b" * 1000, go), out, "slow")
        wait_until(lambda: _spool_files(s), what="the slow upload's spool file")
        with s.client() as c:  # another client meanwhile: not held up
            r = c.post("/v1/assets", params={"filename": "fast.bin"}, content=os.urandom(100_000))
            assert r.status_code == 201, r.text
        # the server gives up on the silent client: its spool file goes
        wait_until(lambda: not _spool_files(s), what="the slow upload's spool file removed")
        go.set()
        slow.join(60)
        r = out["slow"]
        assert isinstance(r, httpx.Response), r
        assert r.status_code == 408 and r.headers["content-type"] == PROBLEM, r.text
        assert "MICROBAKE_UPLOAD_READ_TIMEOUT" in r.json()["detail"]
        assert _spool_files(s) == []
    finally:
        s.stop()


def test_uploads_beyond_the_concurrency_cap_get_503_with_retry_after(tmp_path: Path) -> None:
    n = 2
    s = Service(tmp_path, env={"MICROBAKE_MAX_CONCURRENT_UPLOADS": str(n)})
    try:
        go, out = threading.Event(), {}
        threads = [_post_in_thread(s, _trickle(bytes([i]) * 500, b"x" * 500, go), out, f"u{i}") for i in range(n)]
        wait_until(lambda: len(_spool_files(s)) == n, what=f"{n} uploads in progress")
        with s.client() as c:
            r = c.post("/v1/assets", params={"filename": "extra.bin"}, content=b"extra")
            assert r.status_code == 503 and r.headers["content-type"] == PROBLEM, r.text
            assert int(r.headers["retry-after"]) > 0 and "MICROBAKE_MAX_CONCURRENT_UPLOADS" in r.json()["detail"]
            go.set()
            for t in threads:
                t.join(60)
            assert [out[f"u{i}"].status_code for i in range(n)] == [201] * n
            # the slots are free again
            assert c.post("/v1/assets", params={"filename": "later.bin"}, content=b"later").status_code == 201
        assert _spool_files(s) == []
    finally:
        s.stop()


def _work_folder(data: Path, age: float) -> Path:
    d = data / "work" / f"job-{uuid.uuid4()}-{uuid.uuid4().hex[:8]}"
    (d / "sub").mkdir(parents=True)
    (d / "sub" / "in0").write_bytes(b"left by a crashed run")
    t = time.time() - age
    os.utime(d, (t, t))
    return d


def test_work_folders_of_crashed_runs_are_removed_at_start_and_by_gc(tmp_path: Path) -> None:
    data = tmp_path / "data"
    old = _work_folder(data, age=3600)
    young = _work_folder(data, age=0)  # as a worker's folder for the job it just claimed
    s = Service(tmp_path, env={"MICROBAKE_STALE_AFTER": "600"})  # the grace: a young folder stays
    s.stop()  # serve's start cleans before it answers; `microbake gc` runs on its own below
    assert not old.exists() and young.exists()
    old2 = _work_folder(data, age=3600)
    r = subprocess.run([str(BIN / "microbake"), "gc"], env=s.env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["work_folders_removed"] == 1
    assert not old2.exists() and young.exists()
