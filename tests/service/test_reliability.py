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
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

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


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A real 2 MiB filesystem (tmpfs; needs root), unmounted afterwards."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _files_under(d: Path) -> list[Path]:
    return [p for p in d.rglob("*") if p.is_file()] if d.is_dir() else []


def test_a_full_disk_answers_507_stores_nothing_and_readyz_reports_it(tmp_path: Path, small_disk: Path) -> None:
    import hashlib

    data = small_disk / "data"
    env = {"MICROBAKE_DATA_DIR": str(data), "MICROBAKE_MIN_FREE_BYTES": str(256 * 1024)}
    s = Service(tmp_path, env=env)
    try:
        with s.client() as c:
            ready = c.get("/readyz")
            assert ready.status_code == 200 and ready.json()["checks"]["disk"] == "ok", ready.text
            big = os.urandom(3 << 20)  # more than the whole disk
            sha = hashlib.sha256(big).hexdigest()
            for kw in (
                {"params": {"filename": "big.bin"}, "content": big},
                {"files": {"file": ("big.glb", big)}},
            ):
                r = c.post("/v1/assets", **kw)
                assert r.status_code == 507 and r.headers["content-type"] == PROBLEM, r.text
                assert "disk is full" in r.json()["detail"]
                # nothing half-written: no spool file, no blob, no record
                assert _files_under(data / "tmp") == [] and _files_under(data / "blobs") == []
                assert c.get(f"/v1/assets/{sha}").status_code == 404
            # the disk filled by something else: /readyz says so, uploads are 507
            filler = data / "filler"
            with open(filler, "wb") as f:
                try:
                    while True:
                        f.write(b"\0" * 65536)
                        f.flush()
                except OSError:
                    pass
            ready = c.get("/readyz")
            assert ready.status_code == 503 and ready.headers["content-type"] == PROBLEM, ready.text
            assert "MICROBAKE_MIN_FREE_BYTES" in ready.json()["checks"]["disk"]
            assert "disk" in ready.json()["detail"]
            small = os.urandom(200_000)
            r = c.post("/v1/assets", params={"filename": "small.bin"}, content=small)
            assert r.status_code == 507 and r.headers["content-type"] == PROBLEM, r.text
            assert _files_under(data / "tmp") == [] and _files_under(data / "blobs") == []
            filler.unlink()
            assert c.get("/readyz").status_code == 200
            r = c.post("/v1/assets", params={"filename": "small.bin"}, content=small)
            assert r.status_code == 201, r.text
    finally:
        s.stop()


def _raw_post(port: int, headers: str, total: int) -> tuple[bytes, list]:  # type: ignore[type-arg]
    """Sends a POST with a ``total``-byte body from a thread while reading the answer."""
    import socket

    sock = socket.create_connection(("127.0.0.1", port), timeout=60)
    head = f"POST /v1/assets?filename=a.bin HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Length: {total}\r\n"
    sock.sendall((head + headers + "\r\n").encode())
    errors: list = []  # type: ignore[type-arg]

    def send() -> None:
        sent, chunk = 0, b"x" * 65536
        try:
            while sent < total:
                sock.sendall(chunk)
                sent += len(chunk)
        except OSError as e:
            errors.append(e)

    t = threading.Thread(target=send)
    t.start()
    got = b""
    try:
        while not (b"\r\n\r\n" in got and got.rstrip().endswith(b"}")):
            b = sock.recv(65536)
            if not b:
                break
            got += b
    finally:
        t.join(60)
        sock.close()
    return got, errors


def test_errors_before_the_body_is_read_are_answered_not_reset(tmp_path: Path) -> None:
    s = Service(tmp_path, env={"MICROBAKE_MAX_UPLOAD_BYTES": "1000", "MICROBAKE_TOKENS": "write:w"})
    try:
        for headers, status in (("Authorization: Bearer w\r\n", 413), ("", 401)):
            got, _ = _raw_post(s.port, headers, 32 << 20)
            head, _, body = got.partition(b"\r\n\r\n")
            assert head.startswith(f"HTTP/1.1 {status} ".encode()), got[:300]
            assert b"application/problem+json" in head.lower()
            assert json.loads(body)["status"] == status
    finally:
        s.stop()


def _bary_inputs(c: httpx.Client, tmp: Path, first: int, n: int) -> list[str]:
    """``n`` distinct small .bary uploads (distinct bytes: no job is answered from a cache)."""
    from tests.dmm_fixtures import displacement_bary

    from .conftest import upload

    shas = []
    for w in range(first, first + n):
        f = tmp / f"b{w}.bary"
        f.write_bytes(displacement_bary(w=w, h=1, level=1)[0])
        shas.append(upload(c, f)["sha256"])
    return shas


def _submit(c: httpx.Client, shas: list[str]) -> list[str]:
    ids = []
    for sha in shas:
        r = c.post("/v1/jobs", json={"kind": "validate", "inputs": {"bary": sha}, "params": {"strict": False}})
        assert r.status_code == 202, r.text
        ids.append(r.json()["id"])
    return ids


def _worker(c: httpx.Client) -> dict:  # type: ignore[type-arg]
    return dict(c.get("/readyz").json()["worker"])


def test_the_worker_is_restarted_every_time_it_is_killed(tmp_path: Path) -> None:
    """SIGKILL of the embedded worker process three times within ten seconds, jobs streaming
    in: it is restarted each time, every job succeeds, /readyz is 200 again."""
    import signal

    from .conftest import wait_job

    s = Service(tmp_path, env={"MICROBAKE_MAX_ATTEMPTS": "10"})  # the kills must not use a job's attempts up
    try:
        with s.client() as c:
            shas = _bary_inputs(c, tmp_path, 2, 24)
            ids = _submit(c, shas[:6])
            pid = wait_until(lambda: (w := _worker(c))["alive"] and w["pid"], what="the worker running")
            for k in range(3):
                os.kill(pid, signal.SIGKILL)
                pid = wait_until(
                    lambda old=pid: (w := _worker(c))["alive"] and w["pid"] != old and w["pid"],
                    what=f"the worker restarted after kill {k + 1}",
                )
                ids += _submit(c, shas[6 + 6 * k : 12 + 6 * k])  # the stream goes on
            assert _worker(c)["restarts"] >= 3
            for job_id in ids:
                done = wait_job(c, job_id, timeout=240)
                assert done["status"] == "succeeded", done
            wait_until(lambda: c.get("/readyz").status_code == 200, what="/readyz 200")
    finally:
        s.stop()


def test_readyz_reports_a_worker_that_consumes_nothing(tmp_path: Path) -> None:
    import signal

    from .conftest import wait_job

    s = Service(tmp_path)  # stale_after 4 s (conftest)
    try:
        with s.client() as c:
            shas = _bary_inputs(c, tmp_path, 40, 2)
            pid = wait_until(lambda: (w := _worker(c))["alive"] and w["pid"], what="the worker running")
            assert _submit(c, shas[:1]) and wait_job(c, _submit(c, shas[1:])[0])["status"] == "succeeded"
            os.kill(pid, signal.SIGSTOP)
            try:
                ids = _submit(c, _bary_inputs(c, tmp_path, 50, 2))
                r = wait_until(lambda: (r := c.get("/readyz")).status_code == 503 and r, timeout=60, what="/readyz 503")
                assert r.headers["content-type"] == PROBLEM
                assert "consumes nothing" in r.json()["checks"]["worker"] and str(pid) in r.json()["detail"]
            finally:
                os.kill(pid, signal.SIGCONT)
            for job_id in ids:
                assert wait_job(c, job_id)["status"] == "succeeded"
            wait_until(lambda: c.get("/readyz").status_code == 200, what="/readyz 200 again")
    finally:
        s.stop()
