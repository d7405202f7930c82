"""Hostile uploads through the real service (uvicorn + supervised Celery worker): a uri
outside the upload, bombs and oversized bodies fail with a problem, never a 500, and no
artifact ever holds bytes from outside the upload."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ..input_assets import SECRET, png_header, quad_gltf, zip_bomb
from .conftest import Service, upload, wait_job


@pytest.fixture(scope="module")
def svc(tmp_path_factory: pytest.TempPathFactory):
    s = Service(tmp_path_factory.mktemp("hostile"), env={"MICROBAKE_MAX_UNPACKED_BYTES": str(256 << 20)})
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


def test_a_zip_bomb_fails_with_a_problem_naming_the_setting(svc: Service, tmp_path: Path) -> None:
    bomb = zip_bomb(tmp_path / "bomb.zip")
    with svc.client() as c:
        done = _omm_job(c, {"mesh": upload(c, bomb)["sha256"]})
        assert done["status"] == "failed" and done["error"]["status"] == 422, done
        assert "MICROBAKE_MAX_UNPACKED_BYTES" in done["error"]["detail"]


def test_a_png_bomb_fails_with_a_problem_naming_the_setting(svc: Service, tmp_path: Path) -> None:
    (tmp_path / "m.obj").write_text("vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    (tmp_path / "bomb.png").write_bytes(png_header(30000, 30000))
    with svc.client() as c:
        inputs = {
            "mesh": upload(c, tmp_path / "m.obj")["sha256"],
            "texture": upload(c, tmp_path / "bomb.png")["sha256"],
        }
        done = _omm_job(c, inputs)
        assert done["status"] == "failed" and done["error"]["status"] == 422, done
        assert "MICROBAKE_MAX_IMAGE_PIXELS" in done["error"]["detail"]


def test_an_accessor_count_of_2_31_is_a_422_not_a_500(svc: Service, tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")
    js = json.loads(path.read_text())
    js["accessors"][1]["count"] = 2**31
    del js["accessors"][1]["bufferView"]
    path.write_text(json.dumps(js))
    with svc.client() as c:
        files = {u: upload(c, path.parent / u)["sha256"] for u in ("quad.bin", "alpha.png")}
        done = _omm_job(c, {"mesh": upload(c, path)["sha256"], "files": files})
        assert done["status"] == "failed" and done["error"]["status"] == 422, done
        assert "MICROBAKE_MAX_UNPACKED_BYTES" in done["error"]["detail"]


def test_a_job_body_over_the_limit_is_a_413_with_or_without_content_length(svc: Service) -> None:
    body = json.dumps({"kind": "omm", "inputs": {"mesh": "0" * 64}, "params": {"x": "y" * (2 << 20)}}).encode()
    with svc.client() as c:
        r = c.post("/v1/jobs", content=body, headers={"Content-Type": "application/json"})
        assert r.status_code == 413 and r.headers["content-type"] == "application/problem+json", r.text
        assert "MICROBAKE_MAX_JOB_BODY_BYTES" in r.json()["detail"]

        def chunks():
            for k in range(0, len(body), 64 << 10):
                yield body[k : k + (64 << 10)]

        r = c.post("/v1/jobs", content=chunks(), headers={"Content-Type": "application/json"})
        assert "content-length" not in {k.lower() for k in r.request.headers}
        assert r.status_code == 413 and "max_job_body_bytes" in r.json()["detail"]
        # a body under the limit still reaches the route (here: an unknown asset)
        r = c.post("/v1/jobs", json={"kind": "omm", "inputs": {"mesh": "0" * 64}, "params": {}})
        assert r.status_code in (404, 422) and r.status_code != 413, r.text


def test_a_failing_jobs_problem_names_inputs_not_server_paths(svc: Service, tmp_path: Path) -> None:
    path = quad_gltf(tmp_path / "asset")
    (tmp_path / "m.obj").write_text("vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    (tmp_path / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"not really" * 10)
    bad_dmm_mesh = tmp_path / "bad.obj"
    bad_dmm_mesh.write_text("f 1 x 3\n")
    with svc.client() as c:
        jobs = [
            # a .gltf without its files map: 'quad.bin' is not there
            ({"mesh": upload(c, path)["sha256"]}, "quad.gltf"),
            # a texture OpenImageIO cannot read
            (
                {
                    "mesh": upload(c, tmp_path / "m.obj")["sha256"],
                    "texture": upload(c, tmp_path / "broken.png")["sha256"],
                },
                "broken.png",
            ),
        ]
        for inputs, name in jobs:
            done = _omm_job(c, inputs)
            detail = done["error"]["detail"]
            assert done["status"] == "failed" and name in detail, done
            for leak in (str(svc.data), "/tmp", "/work", "job-", "microbake-img"):
                assert leak not in detail, (leak, detail)


BAD = Path(__file__).resolve().parents[3] / "shared" / "assets" / "bad"


@pytest.mark.parametrize("asset", sorted(p.name for p in BAD.iterdir() if p.is_dir()))
def test_the_shared_bad_assets_never_get_a_5xx(svc: Service, tmp_path: Path, asset: str) -> None:
    # every job kind that takes a mesh or a file, with the bad asset in each role: the answer
    # and the job's problem are 4xx (or the job succeeds), never a server fault
    import numpy as np

    from microbake import images

    from ..dmm_fixtures import displacement_bary

    mesh = next(p for p in (BAD / asset).iterdir() if p.suffix.lower() in (".obj", ".stl", ".ply", ".gltf", ".glb"))
    bary_file = tmp_path / "disp.bary"
    bary_file.write_bytes(displacement_bary(w=1, h=1, level=2, with_indices=False)[0])
    png = tmp_path / "alpha.png"
    images.save_png(png, np.dstack([np.zeros((8, 8, 3), np.uint8), np.tile(np.arange(8, dtype=np.uint8) * 32, (8, 1))]))
    with svc.client() as c:
        m, b, t = upload(c, mesh)["sha256"], upload(c, bary_file)["sha256"], upload(c, png)["sha256"]
        jobs = [
            ("omm", {"mesh": m, "texture": t}, {"level": 2}),
            ("dmm-compress", {"bary": b, "mesh": m}, {}),
            ("validate", {"bary": m}, {}),
            ("validate", {"bary": b, "mesh": m}, {}),
        ]
        for kind, inputs, params in jobs:
            r = c.post("/v1/jobs", json={"kind": kind, "inputs": inputs, "params": params})
            assert r.status_code < 500, (kind, r.text)
            if r.status_code >= 400:
                continue
            j = wait_job(c, r.json()["id"])
            assert j["status"] in ("succeeded", "failed"), j
            if j["status"] == "failed":
                assert j["error"]["status"] < 500, (asset, kind, j["error"])
