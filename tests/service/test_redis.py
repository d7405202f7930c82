"""The Redis deployment as local processes: the API only enqueues, two `microbake worker`
processes (Celery prefork) bake; the README walkthrough, a worker killed mid-bake."""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import Service, kill_mid_bake, upload, wait_job
from .test_embedded import check_readme_walkthrough


@pytest.fixture(scope="module")
def svc(tmp_path_factory: pytest.TempPathFactory, redis_url: str):
    s = Service(tmp_path_factory.mktemp("redis"), env={"MICROBAKE_BROKER_URL": redis_url}, workers=2)
    yield s
    s.stop()


def test_api_only_enqueues_and_readyz_sees_redis(svc: Service) -> None:
    with svc.client() as c:
        assert c.get("/readyz").json()["checks"]["broker"] == "ok"
    assert "embedded worker" not in svc.api.output()


def test_readme_walkthrough_against_redis(svc: Service, tmp_path: Path) -> None:
    check_readme_walkthrough(svc.url, tmp_path)


def test_jobs_spread_over_both_workers(svc: Service, tmp_path: Path) -> None:
    from tests.dmm_fixtures import displacement_bary

    with svc.client() as c:
        ids = []
        for k in range(6):
            data, _ = displacement_bary(w=3 + k, h=3, level=5, kind="noise")
            (tmp_path / f"d{k}.bary").write_bytes(data)
            sha = upload(c, tmp_path / f"d{k}.bary")["sha256"]
            ids.append(c.post("/v1/jobs", json={"kind": "dmm-compress", "inputs": {"bary": sha}}).json()["id"])
        done = [wait_job(c, i) for i in ids]
    assert all(j["status"] == "succeeded" for j in done)
    assert len({j["worker"] for j in done}) >= 2, [j["worker"] for j in done]


def test_sigkill_of_a_worker_mid_bake(svc: Service, slow_obj: tuple[Path, Path]) -> None:
    obj, png = slow_obj
    with svc.client() as c:
        inputs = {"mesh": upload(c, obj)["sha256"], "texture": upload(c, png)["sha256"]}
        kill_mid_bake(c, inputs, {"level": 12, "format": 2})  # not the embedded test's params: no cache hit


def test_enqueue_failure_is_503_and_a_retry_bakes_once(tmp_path: Path) -> None:
    """Redis down at POST /v1/jobs: 503 + Retry-After and no job recorded; the same request
    (same Idempotency-Key) once Redis is back makes one job, which bakes once."""
    import re
    import shutil
    import subprocess

    from tests.dmm_fixtures import displacement_bary

    from .conftest import free_port, wait_until

    port = free_port()
    args = [
        shutil.which("redis-server"),
        "--port",
        str(port),
        "--bind",
        "127.0.0.1",
        "--save",
        "",
        "--appendonly",
        "no",
    ]

    def start_redis() -> subprocess.Popen[bytes]:
        import redis

        p = subprocess.Popen([*args, "--dir", str(tmp_path)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wait_until(lambda: _pings(redis.Redis(port=port)), what="redis-server answering")
        return p

    redis_proc = start_redis()
    s = Service(tmp_path, env={"MICROBAKE_BROKER_URL": f"redis://127.0.0.1:{port}/0"}, workers=1)
    try:
        data, _ = displacement_bary(w=2, h=2, level=2)
        (tmp_path / "d.bary").write_bytes(data)
        with s.client() as c:
            body = {"kind": "validate", "inputs": {"bary": upload(c, tmp_path / "d.bary")["sha256"]}}
            key = {"Idempotency-Key": "ghost-1"}
            redis_proc.terminate()
            redis_proc.wait()
            r = c.post("/v1/jobs", json=body, headers=key)
            assert r.status_code == 503 and r.headers["content-type"] == "application/problem+json", r.text
            assert int(r.headers["retry-after"]) > 0 and "not recorded" in r.json()["detail"]
            assert c.get("/v1/jobs").json()["total"] == 0  # no ghost for the reaper to bake later
            m = re.search(r"^microbake_enqueue_failures_total (\S+)$", c.get("/metrics").text, re.M)
            assert m and float(m.group(1)) == 1.0
            redis_proc = start_redis()
            r = wait_until(lambda: (x := c.post("/v1/jobs", json=body, headers=key)).status_code != 503 and x)
            assert r.status_code == 202, r.text
            assert wait_job(c, r.json()["id"])["status"] == "succeeded"
            again = c.post("/v1/jobs", json=body, headers=key)
            assert again.status_code == 200 and again.json()["id"] == r.json()["id"]
            assert c.get("/v1/jobs").json()["total"] == 1
    finally:
        s.stop()
        redis_proc.terminate()
        redis_proc.wait()


def _pings(r) -> bool:  # type: ignore[no-untyped-def]
    import redis

    try:
        return bool(r.ping())
    except redis.ConnectionError:
        return False
