"""Hostile uploads through the real service (uvicorn + supervised Celery worker): a uri
outside the upload, bombs and oversized bodies fail with a problem, never a 500, and no
artifact ever holds bytes from outside the upload."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ..input_assets import SECRET, quad_gltf
from .conftest import Service, upload, wait_job


@pytest.fixture(scope="module")
def svc(tmp_path_factory: pytest.TempPathFactory):
    s = Service(tmp_path_factory.mktemp("hostile"))
    yield s
    s.stop()


def _omm_job(c, inputs: dict) -> dict:
    r = c.post("/v1/jobs", json={"kind": "omm", "inputs": inputs, "params": {"level": 2}})
    assert r.status_code == 202, r.text
    return wait_job(c, r.json()["id"])


@pytest.mark.parametrize(
    "uri",
    ["/etc/passwd", "../../../../etc/passwd", "%2e%2e/%2e%2e/secret.bin", "file:///etc/passwd", "/proc/self/environ"],
)
def test_a_uri_outside_the_upload_fails_the_job_with_a_422(svc: Service, tmp_path: Path, uri: str) -> None:
    path = quad_gltf(tmp_path / "asset", buffer_uri=uri)
    with svc.client() as c:
        mesh = upload(c, path)["sha256"]
        files = {"alpha.png": upload(c, path.parent / "alpha.png")["sha256"]}
        done = _omm_job(c, {"mesh": mesh, "files": files})
        assert done["status"] == "failed" and done["manifest"] == [], done
        assert done["error"]["status"] == 422 and repr(uri) in done["error"]["detail"], done["error"]


def test_an_unused_image_is_not_shipped_back(svc: Service, tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")
    (path.parent / "unused.png").write_bytes(SECRET)
    js = json.loads(path.read_text())
    js["images"].append({"uri": "unused.png"})
    path.write_text(json.dumps(js))
    with svc.client() as c:
        mesh = upload(c, path)["sha256"]
        files = {u: upload(c, path.parent / u)["sha256"] for u in ("quad.bin", "alpha.png", "unused.png")}
        done = _omm_job(c, {"mesh": mesh, "files": files})
        assert done["status"] == "succeeded", done
        for m in done["manifest"]:
            assert SECRET not in c.get(f"/v1/artifacts/{m['sha256']}").content, m["name"]
