"""The embedded default end to end: `microbake serve` (uvicorn + supervised Celery worker on
the filesystem broker), httpx against it, the README walkthrough verbatim."""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import httpx
import pytest

from microbake import bary

from .conftest import GVF_DIR, ROOT, SHARED, Service, kill_mid_bake, upload, wait_job, wait_until

PROBLEM = "application/problem+json"


@pytest.fixture(scope="module")
def svc(tmp_path_factory: pytest.TempPathFactory):
    s = Service(tmp_path_factory.mktemp("embedded"))
    yield s
    s.stop()


def walkthrough() -> str:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"<!-- walkthrough -->\n```sh\n(.*?)```", text, re.S)
    assert m, "the README has no walkthrough block"
    return m.group(1)


def run_walkthrough(url: str, cwd: Path, token: str | None = None) -> tuple[subprocess.CompletedProcess[str], Path]:
    """Runs the README's block from ``cwd`` (standing in for the checkout, with ``TMPDIR``
    beside it); returns the result and the folder it worked in (its ``mktemp -d``)."""
    tmp = cwd.parent / f"{cwd.name}-tmpdir"
    tmp.mkdir()
    env = dict(os.environ, MB=url, SHARED=str(SHARED), TMPDIR=str(tmp))
    env.pop("TOKEN", None)
    if token is not None:
        env["TOKEN"] = token
    r = subprocess.run(["bash", "-c", walkthrough()], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    made = list(tmp.iterdir())
    assert len(made) <= 1, made
    return r, (made[0] if made else tmp)


def check_walkthrough_outputs(r: subprocess.CompletedProcess[str], cwd: Path, work: Path) -> None:
    assert r.returncode == 0, r.stdout + r.stderr
    assert list(cwd.iterdir()) == []  # nothing written where it was started (the checkout)
    assert f"working in {work}" in r.stdout
    names = {p.name for p in work.iterdir()}
    assert {"GlassVaseFlowers.omm.glb", "GlassVaseFlowers.bary", "preview.png", "stats.json"} <= names
    assert bary.validate((work / "GlassVaseFlowers.bary").read_bytes()) == []
    validation, stats = [json.loads(line) for line in r.stdout.strip().splitlines()[-2:]]
    assert validation["valid"] and validation["strict_valid"] and validation["problems"] == []
    assert stats["primitives"][0]["material"] == "Flowers" and stats["omm_count"] > 0


def check_readme_walkthrough(url: str, tmp_path: Path, token: str | None = None) -> None:
    """The README's walkthrough, verbatim, from an empty folder: it succeeds, writes only
    into its temporary folder, and the outputs are right."""
    cwd = tmp_path / "checkout"
    cwd.mkdir()
    r, work = run_walkthrough(url, cwd, token)
    check_walkthrough_outputs(r, cwd, work)


def test_readme_walkthrough_verbatim(svc: Service, tmp_path: Path) -> None:
    check_readme_walkthrough(svc.url, tmp_path)


def test_assets_are_content_addressed(svc: Service, tmp_path: Path) -> None:
    data = (SHARED / "vectors" / "bary" / "valid").glob("*.bary").__next__().read_bytes()
    with svc.client() as c:
        r1 = c.post(
            "/v1/assets",
            params={"filename": "a.bary"},
            content=data,
            headers={"content-type": "application/octet-stream"},
        )
        assert r1.status_code == 201 and r1.json()["media_type"] == "model/vnd.bary"
        assert r1.json()["size"] == len(data) and r1.headers["location"].endswith(r1.json()["sha256"])
        r2 = c.post("/v1/assets", files={"file": ("other-name.bary", data)})
        assert r2.status_code == 200 and r2.json() == r1.json()
        sha = r1.json()["sha256"]
        got = c.get(f"/v1/assets/{sha}")
        assert got.status_code == 200 and got.content == data and got.headers["etag"] == f'"{sha}"'
        head = c.head(f"/v1/assets/{sha}")
        assert head.status_code == 200 and head.headers["content-length"] == str(len(data))
        for bad, code in (("0" * 64, 404), ("xyz", 422)):
            r = c.get(f"/v1/assets/{bad}")
            assert r.status_code == code and r.headers["content-type"] == PROBLEM
            assert r.json()["status"] == code and r.json()["detail"]


def test_jobs_lifecycle_cache_idempotency_list(svc: Service, tmp_path: Path) -> None:
    bary_file = SHARED / "vectors" / "bary" / "valid" / "disp_dispc1_bird_lvl3_2tri.bary"
    with svc.client() as c:
        sha = upload(c, bary_file)["sha256"]
        body = {"kind": "validate", "inputs": {"bary": sha}, "params": {"strict": True}}
        r = c.post("/v1/jobs", json=body, headers={"Idempotency-Key": "k-1"})
        assert r.status_code == 202, r.text
        job = r.json()
        assert job["status"] in ("queued", "running", "succeeded") and job["params"] == {"strict": True}
        again = c.post("/v1/jobs", json={**body, "params": {}}, headers={"Idempotency-Key": "k-1"})
        assert again.status_code == 200 and again.json()["id"] == job["id"]
        done = wait_job(c, job["id"])
        assert done["status"] == "succeeded" and done["validation"]["passed"] is True
        assert done["progress"] == 1.0 and done["finished_at"] and done["started_at"]
        assert done["manifest"][0]["name"] == "validation.json"
        # an identical request (defaults spelled out or not) is answered from the finished job:
        # no new job is recorded, none is sent to the worker, the finished job is unchanged
        before = c.get("/v1/jobs").json()["total"]
        cached = c.post("/v1/jobs", json={**body, "params": {}})
        assert cached.status_code == 200 and cached.json()["cached"] is True and cached.json()["id"] == job["id"]
        assert "location" not in cached.headers
        assert c.get("/v1/jobs").json()["total"] == before
        assert c.get(f"/v1/jobs/{job['id']}").json() == done
        listing = c.get("/v1/jobs", params={"status": "succeeded", "kind": "validate", "limit": 1}).json()
        assert listing["total"] >= 1 and len(listing["items"]) == 1
        art = done["manifest"][0]["sha256"]
        assert json.loads(c.get(f"/v1/artifacts/{art}").content)["passed"] is True
        # cancel a finished job: 409; retry a succeeded one: 409
        assert c.post(f"/v1/jobs/{job['id']}/cancel").status_code == 409
        assert c.post(f"/v1/jobs/{job['id']}/retry").status_code == 409


def test_failing_job_has_a_problem_and_can_be_retried(svc: Service) -> None:
    bary_file = SHARED / "vectors" / "bary" / "valid" / "disp_dispc1_bird_lvl3_2tri.bary"
    with svc.client() as c:
        sha = upload(c, bary_file)["sha256"]
        r = c.post("/v1/jobs", json={"kind": "omm", "inputs": {"mesh": sha}, "params": {"level": 3}})
        assert r.status_code == 202
        failed = wait_job(c, r.json()["id"])
        assert failed["status"] == "failed"
        assert failed["error"]["status"] == 422 and ".glb, .gltf, .zip" in failed["error"]["detail"]
        retried = c.post(f"/v1/jobs/{failed['id']}/retry")
        assert retried.status_code == 202 and retried.json()["status"] == "queued"
        assert wait_job(c, failed["id"])["status"] == "failed"


def test_dmm_compress_job(svc: Service, tmp_path: Path) -> None:
    from tests.dmm_fixtures import displacement_bary

    data, _ = displacement_bary(w=4, h=4, level=4, kind="detail")
    (tmp_path / "d.bary").write_bytes(data)
    with svc.client() as c:
        sha = upload(c, tmp_path / "d.bary")["sha256"]
        r = c.post("/v1/jobs", json={"kind": "dmm-compress", "inputs": {"bary": sha}, "params": {"psnr": 45}})
        done = wait_job(c, r.json()["id"])
        assert done["status"] == "succeeded", done
        out = next(m for m in done["manifest"] if m["name"].endswith(".dispc1.bary"))
        blob = c.get(f"/v1/artifacts/{out['sha256']}").content
        assert bary.validate(blob) == [] and done["stats"]["psnr"] >= 45
        v = c.get(f"/v1/artifacts/{out['sha256']}/validation").json()
        assert v["valid"] and v["name"].endswith(".dispc1.bary")
        r = c.post("/v1/jobs", json={"kind": "dmm-compress", "inputs": {"bary": sha}, "params": {"mips": True}})
        done = wait_job(c, r.json()["id"])
        assert done["status"] == "succeeded" and done["stats"]["mip_bytes"] == 32 * 24, done
        out = next(m for m in done["manifest"] if m["name"].endswith(".dispc1.bary"))
        f = bary.from_bytes(c.get(f"/v1/artifacts/{out['sha256']}").content, strict=True)
        assert f.has("UncompressedMips") and f.has("TriangleUncompressedMips")


@pytest.mark.parametrize(
    ("body", "status", "needle"),
    [
        ({"kind": "bake", "inputs": {}}, 422, "kind"),
        ({"kind": "omm", "inputs": {"mesh": "0" * 64}}, 404, "does not exist"),
        ({"kind": "omm", "inputs": {"mesh": "nothex"}}, 422, "inputs.mesh"),
        ({"kind": "omm", "inputs": {"bary": "a" * 64}}, 422, "take inputs"),
        ({"kind": "validate", "inputs": {"bary": "a" * 64}, "params": {"strict": "maybe"}}, 422, "params.strict"),
        ({"kind": "omm", "inputs": {"mesh": "a" * 64}, "params": {"level": 13}}, 422, "params.level"),
        ({"kind": "omm", "inputs": {"mesh": "a" * 64}, "params": {"levle": 3}}, 422, "params.levle"),
    ],
)
def test_bad_requests_are_problem_json(svc: Service, body: dict, status: int, needle: str) -> None:
    with svc.client() as c:
        r = c.post("/v1/jobs", json=body)
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == PROBLEM
    p = r.json()
    assert p["status"] == status and p["title"] and needle in p["detail"], p


def test_health_ready_metrics_openapi(svc: Service) -> None:
    with svc.client() as c:
        assert c.get("/healthz").json() == {"status": "ok"}
        ready = c.get("/readyz").json()
        assert ready["checks"] == {"database": "ok", "store": "ok", "broker": "ok", "disk": "ok", "worker": "ok"}
        m = c.get("/metrics").text
        assert 'microbake_jobs{state="succeeded"}' in m and "microbake_queue_depth" in m
        values = {
            line.rsplit(" ", 1)[0]: float(line.rsplit(" ", 1)[1]) for line in m.splitlines() if not line.startswith("#")
        }
        # every succeeded job has a duration; the buckets are cumulative up to the count
        assert values["microbake_job_duration_seconds_count"] == values['microbake_jobs{state="succeeded"}']
        buckets = [v for k, v in values.items() if k.startswith("microbake_job_duration_seconds_bucket")]
        assert buckets == sorted(buckets) and buckets[-1] == values["microbake_job_duration_seconds_count"]
        spec = c.get("/openapi.json").json()
        assert spec["openapi"].startswith("3.1")
        ops = {op["operationId"] for path in spec["paths"].values() for op in path.values()}
        assert {
            "upload_asset",
            "create_job",
            "get_job",
            "list_jobs",
            "cancel_job",
            "retry_job",
            "download_artifact",
            "get_artifact_validation",
            "get_artifact_stats",
        } <= ops
        # this server runs open: a token is optional on every route that declares one
        by_id = {op["operationId"]: op for path in spec["paths"].values() for op in path.values()}
        assert by_id["create_job"]["security"] == [{"bearer": ["write"]}, {}]
        assert by_id["get_job"]["security"] == [{"bearer": ["read"]}, {}] and by_id["healthz"]["security"] == []
        assert "runs open" in spec["components"]["securitySchemes"]["bearer"]["description"]
        assert c.get("/nope").headers["content-type"] == PROBLEM


def test_sigkill_of_the_worker_mid_bake(svc: Service, slow_obj: tuple[Path, Path]) -> None:
    """The reaper re-queues the job of the killed process: it succeeds, once."""
    obj, png = slow_obj
    with svc.client() as c:
        inputs = {"mesh": upload(c, obj)["sha256"], "texture": upload(c, png)["sha256"]}
        kill_mid_bake(c, inputs, {"level": 12})


def test_upload_limit(tmp_path: Path) -> None:
    s = Service(tmp_path, env={"MICROBAKE_MAX_UPLOAD_BYTES": "1000"})
    try:
        with s.client() as c:
            r = c.post("/v1/assets", params={"filename": "big.bin"}, content=b"x" * 5000)
            assert r.status_code == 413 and r.headers["content-type"] == PROBLEM
            assert "limit of 1000 bytes" in r.json()["detail"]
            assert c.post("/v1/assets", params={"filename": "ok.bin"}, content=b"x" * 500).status_code == 201
            assert c.post("/v1/assets", content=b"x").status_code == 422
            # multipart streams into the spool part by part: the limit holds with no
            # Content-Length (chunked), and nothing is left behind in the spool folder
            boundary = "b0undary"
            ctype = {"content-type": f"multipart/form-data; boundary={boundary}"}

            def body(*parts: tuple[str, str | None, bytes], close: bool = True) -> bytes:
                out = b""
                for name, fname, data in parts:
                    disp = f'form-data; name="{name}"' + (f'; filename="{fname}"' if fname else "")
                    out += f"--{boundary}\r\nContent-Disposition: {disp}\r\n\r\n".encode() + data + b"\r\n"
                return out + (f"--{boundary}--\r\n".encode() if close else b"")

            def chunked(data: bytes):  # a generator body: httpx sends it chunked
                for i in range(0, len(data), 300):
                    yield data[i : i + 300]

            spool_dir = s.data / "tmp"
            big = body(("file", "big.glb", b"y" * 5000))
            r = c.post("/v1/assets", content=chunked(big), headers=ctype)
            assert r.status_code == 413 and "limit of 1000 bytes" in r.json()["detail"], r.text
            payload = bytes(range(256)) * 3
            r = c.post(
                "/v1/assets", content=chunked(body(("note", None, b"hello"), ("file", "m.bin", payload))), headers=ctype
            )
            assert r.status_code == 201, r.text
            assert r.json()["filename"] == "m.bin" and r.json()["size"] == len(payload)
            assert c.get(f"/v1/assets/{r.json()['sha256']}").content == payload
            cases = [
                (body(("file", "t.bin", b"z" * 100), close=False), 400, "closing boundary"),
                (body(("note", None, b"x")), 422, "no file part"),
                (body(("a", "a.bin", b"1"), ("b", "b.bin", b"2")), 422, "more than one file part"),
            ]
            for data, code, needle in cases:
                r = c.post("/v1/assets", content=data, headers=ctype)
                assert r.status_code == code and r.headers["content-type"] == PROBLEM, r.text
                assert needle in r.json()["detail"]
            r = c.post("/v1/assets", content=big, headers={"content-type": "multipart/form-data"})
            assert r.status_code == 400 and "no boundary" in r.json()["detail"]
            assert list(spool_dir.iterdir()) == []  # every rejected upload's spool file is gone
    finally:
        s.stop()


def test_auth_scopes(tmp_path: Path) -> None:
    s = Service(tmp_path, env={"MICROBAKE_TOKENS": "read:r-token,write:w-token"})
    try:
        with s.client() as anon, s.client("r-token") as reader, s.client("w-token") as writer:
            r = anon.get("/v1/jobs")
            assert r.status_code == 401 and r.headers["content-type"] == PROBLEM
            assert "Bearer" in r.headers["www-authenticate"] and "Authorization" in r.json()["detail"]
            assert reader.get("/v1/jobs").status_code == 200
            r = reader.post("/v1/assets", params={"filename": "a.bin"}, content=b"abc")
            assert r.status_code == 403 and "read scope" in r.json()["detail"]
            assert writer.post("/v1/assets", params={"filename": "a.bin"}, content=b"abc").status_code == 201
            assert s.client("wrong").get("/v1/jobs").status_code == 401
            assert anon.get("/healthz").status_code == 200  # probes stay open
    finally:
        s.stop()


def test_serve_refuses_an_open_non_loopback_address(tmp_path: Path) -> None:
    env = dict(os.environ, MICROBAKE_DATA_DIR=str(tmp_path))
    env.pop("MICROBAKE_TOKENS", None)
    r = subprocess.run(
        [str(Path(os.sys.executable).parent / "microbake"), "serve", "--host", "0.0.0.0", "--port", "0"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "no tokens configured" in r.stderr


def test_python_client(svc: Service) -> None:
    from microbake.api.client import ApiProblem, Client

    bary_file = SHARED / "vectors" / "bary" / "valid" / "disp_dispc1_bird_lvl3_2tri.bary"
    with Client(svc.url) as mb:
        asset = mb.upload(bary_file)
        job = mb.wait(mb.submit("validate", {"bary": asset.sha256}, {"strict": False}).id)
        assert job.status == "succeeded" and job.validation and job.validation["passed"]
        assert b"passed" in mb.artifact(job.manifest[0].sha256)
        assert mb.jobs(kind="validate").total >= 1
        with pytest.raises(ApiProblem) as e:
            mb.job("no-such-job")
        assert e.value.problem.status == 404


def test_gltf_with_files_map_and_glb_inputs(svc: Service, tmp_path: Path) -> None:
    from .conftest import GVF_DIR

    with svc.client() as c:
        gltf = upload(c, GVF_DIR / "GlassVaseFlowers.gltf")["sha256"]
        doc = json.loads((GVF_DIR / "GlassVaseFlowers.gltf").read_text())
        uris = [b["uri"] for b in doc["buffers"]] + [i["uri"] for i in doc["images"]]
        files = {u: upload(c, GVF_DIR / u)["sha256"] for u in uris}
        r = c.post("/v1/jobs", json={"kind": "omm", "inputs": {"mesh": gltf, "files": files}, "params": {"level": 3}})
        done = wait_job(c, r.json()["id"])
        assert done["status"] == "succeeded", done
        glb = next(m for m in done["manifest"] if m["name"].endswith(".omm.glb"))
        data = c.get(f"/v1/artifacts/{glb['sha256']}").content
        (tmp_path / "in.glb").write_bytes(data)
        # the baked .glb as the input of another job: baked again, the same states
        sha = upload(c, tmp_path / "in.glb")["sha256"]
        again = wait_job(
            c, c.post("/v1/jobs", json={"kind": "omm", "inputs": {"mesh": sha}, "params": {"level": 3}}).json()["id"]
        )
        assert again["status"] == "succeeded"
        b1 = next(m for m in done["manifest"] if m["name"].endswith(".bary"))
        b2 = next(m for m in again["manifest"] if m["name"].endswith(".bary"))
        assert b1["sha256"] == b2["sha256"]  # deterministic bytes, content-addressed


def test_soft_time_limit_fails_the_job(tmp_path: Path, slow_obj: tuple[Path, Path]) -> None:
    s = Service(tmp_path, env={"MICROBAKE_JOB_TIME_LIMIT": "30", "MICROBAKE_JOB_SOFT_TIME_LIMIT": "1"})
    try:
        obj, png = slow_obj
        with s.client() as c:
            mesh, tex = upload(c, obj)["sha256"], upload(c, png)["sha256"]
            r = c.post(
                "/v1/jobs", json={"kind": "omm", "inputs": {"mesh": mesh, "texture": tex}, "params": {"level": 12}}
            )
            done = wait_job(c, r.json()["id"], timeout=120)
        assert done["status"] == "failed" and done["error"]["status"] == 504
        assert "time limit" in done["error"]["detail"]
    finally:
        s.stop()


def test_s3_store_end_to_end(tmp_path: Path, moto_url: str) -> None:
    import boto3

    creds = {"AWS_ACCESS_KEY_ID": "test", "AWS_SECRET_ACCESS_KEY": "test", "AWS_DEFAULT_REGION": "us-east-1"}
    s3 = boto3.client(
        "s3", endpoint_url=moto_url, aws_access_key_id="test", aws_secret_access_key="test", region_name="us-east-1"
    )
    s3.create_bucket(Bucket="microbake-e2e")
    s = Service(
        tmp_path,
        env={
            **creds,
            "MICROBAKE_STORE": "s3",
            "MICROBAKE_S3_BUCKET": "microbake-e2e",
            "MICROBAKE_S3_ENDPOINT_URL": moto_url,
        },
    )
    try:
        bary_file = SHARED / "vectors" / "bary" / "valid" / "disp_dispc1_bird_lvl3_2tri.bary"
        with s.client() as c:
            assert c.get("/readyz").json()["checks"]["store"] == "ok"
            sha = upload(c, bary_file)["sha256"]
            data = bary_file.read_bytes()
            assert c.get(f"/v1/assets/{sha}").content == data
            # a range is a ranged GET of the object
            for header, part in (("bytes=3-9", data[3:10]), ("bytes=-4", data[-4:]), ("bytes=10-", data[10:])):
                r = c.get(f"/v1/assets/{sha}", headers={"range": header})
                assert r.status_code == 206 and r.content == part, header
            assert c.get(f"/v1/assets/{sha}", headers={"range": f"bytes={len(data)}-"}).status_code == 416
            done = wait_job(c, c.post("/v1/jobs", json={"kind": "validate", "inputs": {"bary": sha}}).json()["id"])
            assert done["status"] == "succeeded", done
        keys = {k["Key"] for k in s3.list_objects_v2(Bucket="microbake-e2e")["Contents"]}
        assert f"blobs/{sha}" in keys and not (tmp_path / "data" / "blobs").exists()
    finally:
        s.stop()


def test_dmm_compress_job_with_a_mesh(svc: Service, tmp_path: Path) -> None:
    from tests.dmm_fixtures import displacement_bary

    data, indices = displacement_bary(w=3, h=3, level=3, kind="detail", with_indices=False)
    (tmp_path / "d.bary").write_bytes(data)
    (tmp_path / "base.obj").write_text("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in indices.tolist()))
    with svc.client() as c:
        inputs = {"bary": upload(c, tmp_path / "d.bary")["sha256"], "mesh": upload(c, tmp_path / "base.obj")["sha256"]}
        done = wait_job(c, c.post("/v1/jobs", json={"kind": "dmm-compress", "inputs": inputs}).json()["id"])
        assert done["status"] == "succeeded", done
        no_mesh = c.post("/v1/jobs", json={"kind": "dmm-compress", "inputs": {"bary": inputs["bary"]}}).json()
        failed = wait_job(c, no_mesh["id"])
        assert failed["status"] == "failed" and "mesh" in failed["error"]["detail"]


def test_validate_job_checks_the_mesh(svc: Service, tmp_path: Path) -> None:
    from tests.dmm_fixtures import displacement_bary

    data, indices = displacement_bary(w=3, h=2, level=2, with_indices=False)
    (tmp_path / "d.bary").write_bytes(data)
    (tmp_path / "right.obj").write_text("".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in indices.tolist()))
    (tmp_path / "wrong.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with svc.client() as c:
        sha = upload(c, tmp_path / "d.bary")["sha256"]
        results = {}
        for name in ("right.obj", "wrong.obj"):
            body = {"kind": "validate", "inputs": {"bary": sha, "mesh": upload(c, tmp_path / name)["sha256"]}}
            results[name] = wait_job(c, c.post("/v1/jobs", json=body).json()["id"])
    right, wrong = results["right.obj"]["validation"], results["wrong.obj"]["validation"]
    assert right["mesh"] == {"triangles": len(indices), "bary_triangles": len(indices), "matches": True}
    assert right["passed"] is True
    assert wrong["mesh"]["matches"] is False and wrong["passed"] is False


def test_gc_failures_are_logged_and_counted(tmp_path: Path) -> None:
    s = Service(tmp_path, env={"MICROBAKE_GC_INTERVAL": "0"})  # a collection every reaper pass
    try:
        broken = s.data / "blobs" / "zz"
        broken.mkdir(parents=True)
        (broken / ("0" * 62)).symlink_to(tmp_path / "nowhere")  # a blob entry that cannot be read

        def failures() -> float:
            text = httpx.get(f"{s.url}/metrics").text
            return float(re.search(r"^microbake_gc_failures_total (\S+)$", text, re.M).group(1))

        seen = [failures()]
        wait_until(lambda: seen.append(failures()) or seen[-1] >= 2, what="two failed collections")
        assert seen == sorted(seen)
        assert "garbage collection failed" in s.api.output() and "FileNotFoundError" in s.api.output()
    finally:
        s.stop()


def test_host_and_origin_are_checked(svc: Service) -> None:
    """DNS rebinding (a foreign Host) is 400; a cross-origin write without a token is 403;
    same-origin, tool (no Origin) and token-bearing requests work; no CORS unless configured."""
    port = svc.port
    raw = {"content": b"guarded", "params": {"filename": "g.bin"}}
    with svc.client() as c:
        for host in ("evil.example", f"evil.example:{port}", "127.0.0.1:1"):
            r = c.get("/v1/jobs", headers={"Host": host})
            assert r.status_code == 400 and r.headers["content-type"] == PROBLEM, r.text
            assert "MICROBAKE_ALLOWED_HOSTS" in r.json()["detail"]
        for host in (f"localhost:{port}", f"127.0.0.1:{port}", f"[::1]:{port}"):
            assert c.get("/healthz", headers={"Host": host}).status_code == 200
        for cross in (
            {"Origin": "http://evil.example"},
            {"Origin": "null"},
            {"Origin": f"http://localhost:{port + 1}"},
            {"Sec-Fetch-Site": "cross-site"},
        ):
            r = c.post("/v1/assets", headers=cross, **raw)
            assert r.status_code == 403 and r.headers["content-type"] == PROBLEM, (cross, r.text)
            assert "cross-origin" in r.json()["detail"]
            r = c.post("/v1/jobs", headers=cross, json={"kind": "validate", "inputs": {}})
            assert r.status_code == 403, r.text
        assert c.get("/v1/jobs", headers={"Origin": "http://evil.example"}).status_code == 200  # reads: CORS hides them
        assert "access-control-allow-origin" not in c.get("/healthz", headers={"Origin": "http://evil.example"}).headers
        same = {"Origin": f"http://127.0.0.1:{port}", "Sec-Fetch-Site": "same-origin"}
        assert c.post("/v1/assets", headers=same, **raw).status_code in (200, 201)
        assert c.post("/v1/assets", **raw).status_code in (200, 201)  # curl, httpx: no Origin
        token = {"Origin": "http://evil.example", "Authorization": "Bearer any"}
        assert c.post("/v1/assets", headers=token, **raw).status_code in (200, 201)


def test_cors_only_as_configured_and_tokens_with_origins(tmp_path: Path) -> None:
    dash = "http://dash.example:3000"
    s = Service(tmp_path, env={"MICROBAKE_TOKENS": "write:w-token", "MICROBAKE_CORS_ORIGINS": dash})
    try:
        with s.client() as anon, s.client("w-token") as writer:
            pre = anon.options(
                "/v1/jobs",
                headers={
                    "Origin": dash,
                    "Access-Control-Request-Method": "POST",
                    "Access-Control-Request-Headers": "authorization,content-type",
                },
            )
            assert pre.status_code == 200 and pre.headers["access-control-allow-origin"] == dash
            r = writer.post("/v1/assets", params={"filename": "d.bin"}, content=b"dash", headers={"Origin": dash})
            assert r.status_code == 201 and r.headers["access-control-allow-origin"] == dash
            # a dashboard resumes and revalidates downloads: it may send Range / If-None-Match and read the answers'
            pre = anon.options(
                f"/v1/assets/{r.json()['sha256']}",
                headers={
                    "Origin": dash,
                    "Access-Control-Request-Method": "GET",
                    "Access-Control-Request-Headers": "authorization,range,if-none-match,if-range",
                },
            )
            assert pre.status_code == 200, pre.text
            part = writer.get(f"/v1/assets/{r.json()['sha256']}", headers={"Origin": dash, "Range": "bytes=1-"})
            assert part.status_code == 206 and part.content == b"ash"
            exposed = {h.strip().lower() for h in part.headers["access-control-expose-headers"].split(",")}
            assert {"etag", "content-range", "accept-ranges", "content-disposition"} <= exposed
            other = writer.get("/v1/jobs", headers={"Origin": "http://evil.example"})
            assert other.status_code == 200 and "access-control-allow-origin" not in other.headers
            r = anon.post(
                "/v1/assets", params={"filename": "d.bin"}, content=b"x", headers={"Origin": "http://evil.example"}
            )
            assert r.status_code == 403 and r.headers["content-type"] == PROBLEM
            r = writer.post(
                "/v1/assets", params={"filename": "e.bin"}, content=b"e", headers={"Origin": "http://evil.example"}
            )
            assert r.status_code == 201  # a token: not a forgeable browser request
    finally:
        s.stop()


def test_poison_inputs_fail_once_and_a_lost_blob_is_repaired_by_uploading_it(svc: Service, tmp_path: Path) -> None:
    import zipfile

    with svc.client() as c:
        # an inputs.files key no folder can hold: refused at once
        gltf = upload(c, GVF_DIR / "GlassVaseFlowers.gltf")["sha256"]
        body = {"kind": "omm", "inputs": {"mesh": gltf, "files": {"x" * 5000: gltf}}}
        r = c.post("/v1/jobs", json=body)
        assert r.status_code == 422 and "too long" in r.json()["detail"], r.text
        # an OS error while unpacking the input (a zip member name too long for the disk): fails once
        z = tmp_path / "long.zip"
        with zipfile.ZipFile(z, "w") as f:
            f.writestr("scene/" + "n" * 300 + ".gltf", "{}")
        sha = upload(c, z)["sha256"]
        failed = wait_job(c, c.post("/v1/jobs", json={"kind": "omm", "inputs": {"mesh": sha}}).json()["id"])
        assert failed["status"] == "failed" and failed["attempts"] == 1, failed
        assert 400 <= failed["error"]["status"] < 500 and "name too long" in failed["error"]["detail"].lower()
        # a blob lost from the store: a clear failure; uploading the same bytes repairs it
        from tests.dmm_fixtures import displacement_bary

        bary_file = tmp_path / "lost.bary"
        bary_file.write_bytes(displacement_bary(w=5, h=1, level=1)[0])  # bytes no other test uploads
        sha = upload(c, bary_file)["sha256"]
        blob = svc.data / "blobs" / sha[:2] / sha[2:]
        blob.unlink()
        job = c.post("/v1/jobs", json={"kind": "validate", "inputs": {"bary": sha}, "params": {"strict": False}})
        assert job.status_code == 202, job.text  # baked, not answered from a cache
        failed = wait_job(c, job.json()["id"])
        assert failed["status"] == "failed" and failed["attempts"] == 1, failed
        assert failed["error"]["status"] == 422 and "missing from the store" in failed["error"]["detail"]
        r = c.post("/v1/assets", files={"file": (bary_file.name, bary_file.read_bytes())})
        assert r.status_code == 200 and blob.read_bytes() == bary_file.read_bytes(), r.text
        assert c.post(f"/v1/jobs/{failed['id']}/retry").status_code == 202
        assert wait_job(c, failed["id"])["status"] == "succeeded"


def test_health_answers_while_an_upload_is_in_progress(tmp_path: Path) -> None:
    """A slow upload, then its database write held up by a lock this test holds: /healthz and
    /readyz answer meanwhile (the upload's blocking calls run off the event loop)."""
    import sqlite3
    import threading

    s = Service(tmp_path)
    try:
        go = threading.Event()
        data = os.urandom(200_000)
        result: dict = {}

        def trickle():
            yield data[:1000]
            go.wait(60)
            yield data[1000:]

        def send() -> None:
            with s.client() as c:
                result["r"] = c.post("/v1/assets", params={"filename": "slow.bin"}, content=trickle())

        lock = sqlite3.connect(s.data / "microbake.db", timeout=30, isolation_level=None)
        uploader = threading.Thread(target=send)
        uploader.start()
        with s.client() as c:
            assert c.get("/healthz").status_code == 200 and uploader.is_alive()  # mid-body
            lock.execute("BEGIN IMMEDIATE")  # the upload's INSERT must wait for this lock
            go.set()
            import hashlib

            sha = hashlib.sha256(data).hexdigest()
            wait_until(lambda: (s.data / "blobs" / sha[:2] / sha[2:]).exists(), what="the blob stored")
            assert c.get("/healthz").status_code == 200
            assert c.get("/readyz").status_code == 200
            assert uploader.is_alive() and "r" not in result  # answered while the upload waits
        lock.execute("COMMIT")
        uploader.join(60)
        assert result["r"].status_code == 201, result["r"].text
    finally:
        s.stop()
