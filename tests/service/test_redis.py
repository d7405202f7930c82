"""The Redis deployment as local processes: the API only enqueues, two `microbake worker`
processes (Celery prefork) bake; the README walkthrough, a worker killed mid-bake."""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import Service, kill_mid_bake, upload, wait_job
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
        inputs = {"mesh": upload(c, obj)["sha256"], "texture": upload(c, png)["sha256"]}
        kill_mid_bake(c, inputs, {"level": 12, "format": 2})  # not the embedded test's params: no cache hit
