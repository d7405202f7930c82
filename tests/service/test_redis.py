"""The Redis deployment as local processes: the API only enqueues, two `microbake worker`
processes (Celery prefork) bake; the README walkthrough, a worker killed mid-bake."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from .conftest import Service, upload, wait_job
from .test_embedded import check_walkthrough_outputs, run_walkthrough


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
    check_walkthrough_outputs(run_walkthrough(svc.url, tmp_path), tmp_path)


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
        mesh, tex = upload(c, obj)["sha256"], upload(c, png)["sha256"]
        params = {"level": 12, "format": 2}  # not the embedded test's params: no cache hit
        job_id = c.post(
            "/v1/jobs", json={"kind": "omm", "inputs": {"mesh": mesh, "texture": tex}, "params": params}
        ).json()["id"]
        end = time.monotonic() + 60
        while time.monotonic() < end:
            j = c.get(f"/v1/jobs/{job_id}").json()
            if j["status"] == "running" and j["stage"].startswith("baking"):
                break
            time.sleep(0.05)
        assert j["status"] == "running", j
        os.kill(int(j["worker"].rsplit(":", 1)[1]), signal.SIGKILL)
        done = wait_job(c, job_id, timeout=180)
        assert done["status"] == "succeeded" and done["attempts"] >= 2, done
        first = done["finished_at"]
        time.sleep(3)
        later = c.get(f"/v1/jobs/{job_id}").json()
        assert later["status"] == "succeeded" and later["finished_at"] == first
