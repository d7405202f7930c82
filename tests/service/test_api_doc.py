"""The API as documented, against a real token-protected `microbake serve`: the OpenAPI
document's problem bodies and security, /docs and /redoc with no network, artifact and
asset downloads (HEAD, ETag / If-None-Match, Range), strict job params, the README
walkthrough with a token."""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
from pathlib import Path
from typing import Any

import httpx
import jsonschema
import pytest

from .conftest import SHARED, Service, upload, wait_job
from .test_embedded import check_readme_walkthrough

PROBLEM = "application/problem+json"
READ, WRITE = "r-token", "w-token"
BARY = SHARED / "vectors" / "bary" / "valid" / "disp_dispc1_bird_lvl3_2tri.bary"


@pytest.fixture(scope="module")
def svc(tmp_path_factory: pytest.TempPathFactory):
    s = Service(tmp_path_factory.mktemp("apidoc"), env={"MICROBAKE_TOKENS": f"read:{READ},write:{WRITE}"})
    yield s
    s.stop()


@pytest.fixture(scope="module")
def spec(svc: Service) -> dict[str, Any]:
    return httpx.get(f"{svc.url}/openapi.json").json()


@pytest.fixture(scope="module")
def artifact(svc: Service) -> dict[str, Any]:
    """The manifest entry of a finished validate job's report (validation.json)."""
    with svc.client(WRITE) as c:
        sha = upload(c, BARY)["sha256"]
        job = c.post("/v1/jobs", json={"kind": "validate", "inputs": {"bary": sha}}).json()
        done = wait_job(c, job["id"])
    assert done["status"] == "succeeded", done
    entry: dict[str, Any] = done["manifest"][0]
    return entry


def declared(spec: dict[str, Any], method: str, path: str, status: int) -> dict[str, Any]:
    """The response the document declares for ``status`` (or its 4XX / 5XX range)."""
    responses = spec["paths"][path][method.lower()]["responses"]
    found: dict[str, Any] = responses.get(str(status)) or responses[f"{str(status)[0]}XX"]
    return found


def check_against_spec(spec: dict[str, Any], method: str, path: str, r: httpx.Response) -> dict[str, Any]:
    """``r`` is a problem whose body validates against the schema the document declares for it."""
    assert r.headers["content-type"] == PROBLEM, (r.status_code, r.headers)
    content = declared(spec, method, path, r.status_code)["content"]
    assert list(content) == [PROBLEM]
    schema = {**content[PROBLEM]["schema"], "components": spec["components"]}
    body: dict[str, Any] = r.json()
    jsonschema.Draft202012Validator(schema).validate(body)
    assert body["status"] == r.status_code and body["detail"]
    return body


def test_every_error_answer_is_documented_as_problem_json(spec: dict[str, Any]) -> None:
    schemas = spec["components"]["schemas"]
    assert "HTTPValidationError" not in schemas and "ValidationError" not in schemas
    assert json.dumps(spec).count("HTTPValidationError") == 0
    for path, item in spec["paths"].items():
        for method, op in item.items():
            codes = op["responses"]
            assert "4XX" in codes and "5XX" in codes, (method, path)
            for code, response in codes.items():
                if code[0] in "45":
                    ref = "ValidationProblem" if code == "422" else "Problem"
                    assert response["content"] == {PROBLEM: {"schema": {"$ref": f"#/components/schemas/{ref}"}}}
    # a validation problem is a problem with status 422 and the failed fields
    problem = {"$ref": "#/components/schemas/ValidationProblem", "components": spec["components"]}
    ok = {"type": "about:blank", "title": "Invalid request", "status": 422, "detail": "kind: ...", "errors": []}
    jsonschema.Draft202012Validator(problem).validate(ok)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.Draft202012Validator(problem).validate({**ok, "status": 400})
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.Draft202012Validator(problem).validate({**ok, "errors": [{"loc": "kind"}]})


def test_security_schemes_and_open_routes(spec: dict[str, Any]) -> None:
    schemes = spec["components"]["securitySchemes"]
    assert list(schemes) == ["bearer"] and schemes["bearer"]["type"] == "http"
    assert schemes["bearer"]["scheme"] == "bearer" and "MICROBAKE_TOKENS" in schemes["bearer"]["description"]
    assert "runs open" not in schemes["bearer"]["description"]  # this server checks tokens
    ops = {op["operationId"]: op for item in spec["paths"].values() for op in item.values()}
    writes = {"upload_asset", "create_job", "cancel_job", "retry_job"}
    reads = {"download_asset", "head_asset", "list_jobs", "get_job", "download_artifact", "head_artifact"}
    reads |= {"get_artifact_validation", "get_artifact_stats"}
    opens = {"healthz", "readyz", "metrics"}
    assert set(ops) == writes | reads | opens
    for name in writes:
        assert ops[name]["security"] == [{"bearer": ["write"]}], name
    for name in reads:
        assert ops[name]["security"] == [{"bearer": ["read"]}], name
    for name in writes | reads:
        assert {"401", "403"} <= set(ops[name]["responses"]), name
    for name in opens:
        assert ops[name]["security"] == [] and "401" not in ops[name]["responses"], name
    assert "Open routes (no token): `GET /healthz`, `GET /readyz`, `GET /metrics`" in spec["info"]["description"]


def test_real_error_bodies_validate_against_the_declared_schemas(svc: Service, spec: dict[str, Any]) -> None:
    omm = {"kind": "omm", "inputs": {"mesh": "0" * 64}}
    json_type = {"content-type": "application/json"}
    with svc.client() as anon, svc.client(READ) as reader, svc.client(WRITE) as writer:
        cases: list[tuple[str, str, httpx.Response]] = [
            ("POST", "/v1/jobs", writer.post("/v1/jobs", json={"kind": "bake", "inputs": {}})),
            ("POST", "/v1/jobs", writer.post("/v1/jobs", content=b"{not json", headers=json_type)),
            ("POST", "/v1/jobs", writer.post("/v1/jobs", json={**omm, "params": {"level": True}})),
            ("POST", "/v1/jobs", writer.post("/v1/jobs", json=omm)),
            ("POST", "/v1/jobs", reader.post("/v1/jobs", json=omm)),
            ("GET", "/v1/jobs", anon.get("/v1/jobs")),
            ("GET", "/v1/jobs", reader.get("/v1/jobs", params={"limit": "many"})),
            ("GET", "/v1/jobs/{job_id}", reader.get("/v1/jobs/no-such-job")),
            ("GET", "/v1/artifacts/{sha256}", reader.get("/v1/artifacts/xyz")),
            ("GET", "/v1/artifacts/{sha256}", reader.get(f"/v1/artifacts/{'0' * 64}")),
            ("GET", "/v1/artifacts/{sha256}/stats", anon.get("/v1/artifacts/x/stats", headers={"host": "a.example"})),
            ("POST", "/v1/jobs/{job_id}/cancel", writer.post("/v1/jobs/no-such-job/cancel")),
        ]  # fmt: skip
        bodies = [check_against_spec(spec, m, p, r) for m, p, r in cases]
    assert [b["status"] for b in bodies] == [422, 422, 422, 404, 403, 401, 422, 404, 422, 404, 400, 404]
    assert bodies[0]["errors"] and bodies[0]["errors"][0]["loc"] == ["body", "kind"]
    assert bodies[2]["errors"][0]["loc"] == ["params", "level"]


def test_schemathesis_server_conforms_to_its_document(svc: Service) -> None:
    """Generated requests (with a write token): no 5xx, and every answer's status, media type,
    headers and body are the ones the document declares; a route that declares security
    refuses the request without its token (ignored_auth)."""
    checks = "not_a_server_error,status_code_conformance,content_type_conformance,response_headers_conformance"
    checks += ",response_schema_conformance,ignored_auth"
    exe = Path(os.sys.executable).parent / "schemathesis"
    r = subprocess.run(
        [str(exe), "run", f"{svc.url}/openapi.json", "-H", f"Authorization: Bearer {WRITE}", "--checks", checks,
         "--max-examples", "15", "--request-timeout", "20", "--exclude-operation-id", "metrics"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]


def test_docs_and_redoc_load_everything_from_the_service(svc: Service) -> None:
    with svc.client() as c:
        for page in ("/docs", "/redoc"):
            r = c.get(page)
            assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
            html = r.text
            refs = re.findall(r"""(?:src|href)\s*=\s*["']([^"']+)["']""", html)
            refs += re.findall(r"""(?:url|spec-url)\s*:\s*["']([^"']+)["']""", html)
            refs += re.findall(r"""spec-url\s*=\s*["']([^"']+)["']""", html)
            assert refs, html
            assert not re.search(r"https?://|//[a-z0-9]", html, re.I), html  # no other host, at all
            scripts = [u for u in refs if u.endswith(".js")]
            assert scripts, html
            for ref in refs:
                assert ref.startswith("/"), ref
                got = c.get(ref)
                assert got.status_code == 200, ref
                if ref.endswith(".js"):
                    assert "javascript" in got.headers["content-type"] and len(got.content) > 100_000, ref
                if ref.endswith(".css"):
                    assert got.headers["content-type"].startswith("text/css"), ref
                if ref == "/openapi.json":
                    assert got.json()["openapi"].startswith("3.1")
        assert '"validatorUrl": null' in c.get("/docs").text  # no online validator badge


def blob_cases(c: httpx.Client, url: str, data: bytes) -> None:
    """GET, HEAD, If-None-Match, Range and If-Range on one blob URL (``data`` its bytes)."""
    n, sha = len(data), hashlib.sha256(data).hexdigest()
    etag = f'"{sha}"'
    full = c.get(url)
    assert full.status_code == 200 and full.content == data
    assert full.headers["etag"] == etag and full.headers["accept-ranges"] == "bytes"
    assert full.headers["content-length"] == str(n) and "immutable" in full.headers["cache-control"]
    head = c.head(url)
    assert head.status_code == 200 and head.content == b""
    for h in ("etag", "accept-ranges", "content-length", "content-type", "content-disposition", "cache-control"):
        assert head.headers[h] == full.headers[h], h
    for inm in (etag, f"W/{etag}", "*", f'"nope", {etag}'):
        for method in ("GET", "HEAD"):
            r = c.request(method, url, headers={"if-none-match": inm})
            assert r.status_code == 304 and r.content == b"" and r.headers["etag"] == etag, (method, inm)
    assert c.get(url, headers={"if-none-match": '"nope"'}).status_code == 200
    ranges = {
        "bytes=0-9": (0, 10),
        "bytes=10-": (10, n),
        "bytes=-5": (n - 5, n),
        f"bytes=-{n + 100}": (0, n),
        f"bytes=3-{n + 1000}": (3, n),
        f"bytes={n - 1}-{n - 1}": (n - 1, n),
        "BYTES = 2 - 4": (2, 5),
        f"bytes={n // 2}-": (n // 2, n),
    }
    for header, (start, stop) in ranges.items():
        r = c.get(url, headers={"range": header})
        assert r.status_code == 206, (header, r.status_code)
        assert r.content == data[start:stop], header
        assert r.headers["content-range"] == f"bytes {start}-{stop - 1}/{n}", header
        assert r.headers["content-length"] == str(stop - start) and r.headers["etag"] == etag
        h = c.head(url, headers={"range": header})
        assert h.status_code == 206 and h.content == b"" and h.headers["content-range"] == r.headers["content-range"]
    # several ranges, another unit, malformed: the whole blob
    for header in ("bytes=0-1,3-4", "items=0-1", "bytes=5-2", "bytes=abc", "bytes=-", "bytes=\u0661-\u0662".encode()):
        r = c.get(url, headers={"range": header})
        assert r.status_code == 200 and r.content == data and "content-range" not in r.headers, header
    # past the end: 416 problem with the size
    for header in (f"bytes={n}-", f"bytes={n + 5}-{n + 9}", "bytes=-0", "bytes=" + "9" * 5000 + "-"):
        r = c.get(url, headers={"range": header})
        assert r.status_code == 416 and r.headers["content-type"] == PROBLEM, header
        assert (
            r.headers["content-range"] == f"bytes */{n}" and r.json()["status"] == 416 and str(n) in r.json()["detail"]
        )
    # If-Range: the range only while the ETag holds
    assert c.get(url, headers={"range": "bytes=0-3", "if-range": etag}).status_code == 206
    for other in ('"nope"', f"W/{etag}", "Wed, 21 Oct 2015 07:28:00 GMT"):
        r = c.get(url, headers={"range": "bytes=0-3", "if-range": other})
        assert r.status_code == 200 and r.content == data, other


def test_artifact_head_etag_and_ranges(svc: Service, spec: dict[str, Any], artifact: dict[str, Any]) -> None:
    url = f"/v1/artifacts/{artifact['sha256']}"
    with svc.client(READ) as c:
        data = c.get(url).content
        assert hashlib.sha256(data).hexdigest() == artifact["sha256"] and len(data) == artifact["size"] > 20
        blob_cases(c, url, data)
        check_against_spec(spec, "GET", "/v1/artifacts/{sha256}", c.get(url, headers={"range": "bytes=99999-"}))
        assert c.head(f"/v1/artifacts/{'0' * 64}").status_code == 404
        assert svc.client().head(url).status_code == 401


def test_asset_ranges_across_store_chunks(svc: Service, tmp_path: Path) -> None:
    """A blob of several store chunks (1 MiB each): ranges that start and end inside and across them."""
    data = os.urandom(3 * (1 << 20) + 17)
    (tmp_path / "big.bin").write_bytes(data)
    with svc.client(WRITE) as c:
        sha = upload(c, tmp_path / "big.bin")["sha256"]
        url = f"/v1/assets/{sha}"
        blob_cases(c, url, data)
        for start, stop in (((1 << 20) - 3, (1 << 20) + 5), (5, 2 * (1 << 20) + 9), (3 << 20, len(data))):
            r = c.get(url, headers={"range": f"bytes={start}-{stop - 1}"})
            assert r.status_code == 206 and r.content == data[start:stop], (start, stop)


def test_client_and_curl_resume_a_download(svc: Service, tmp_path: Path) -> None:
    from microbake.api.client import Client

    data = os.urandom((1 << 20) + 333)
    (tmp_path / "blob.bin").write_bytes(data)
    with Client(svc.url, token=WRITE) as mb:
        sha = mb.upload(tmp_path / "blob.bin").sha256
        statuses: list[int] = []
        mb.http.event_hooks["response"].append(lambda r: statuses.append(r.status_code))
        dest = tmp_path / "out.bin"
        (tmp_path / "out.bin.part").write_bytes(data[:12345])  # an interrupted download
        assert mb.download(sha, dest, kind="assets") == dest
        assert dest.read_bytes() == data and not (tmp_path / "out.bin.part").exists() and statuses == [206]
        (tmp_path / "out.bin.part").write_bytes(b"x" * 100)  # not the blob's first bytes
        with pytest.raises(ValueError, match="does not hash"):
            mb.download(sha, dest, kind="assets")
        assert not (tmp_path / "out.bin.part").exists()
        (tmp_path / "whole.bin.part").write_bytes(data)  # all there: 416, then checked
        assert mb.download(sha, tmp_path / "whole.bin", kind="assets").read_bytes() == data
        assert mb.download(sha, tmp_path / "fresh.bin", kind="assets").read_bytes() == data
        assert statuses[-2:] == [416, 200]
    (tmp_path / "curl.bin").write_bytes(data[:500_000])
    subprocess.run(
        ["curl", "-sf", "-C", "-", "-o", str(tmp_path / "curl.bin"), "-H", f"Authorization: Bearer {READ}",
         f"{svc.url}/v1/assets/{sha}"],
        check=True, timeout=60,
    )  # fmt: skip
    assert (tmp_path / "curl.bin").read_bytes() == data


@pytest.mark.parametrize(
    ("params", "needle"),
    [
        ('{"level": true}', "params.level: Input should be a valid integer (got true)"),
        ('{"level": "4"}', 'params.level: Input should be a valid integer (got "4")'),
        ('{"level": 4.5}', "params.level: Input should be a valid integer"),
        ('{"auto": 1}', "params.auto: Input should be a valid boolean (got 1)"),
        ('{"format": true}', "params.format: Input should be 2 or 4"),
        ('{"texels_per_microtri": Infinity}', "params.texels_per_microtri: Input should be a finite number (got Inf"),
        ('{"cutoff": NaN}', "params.cutoff: Input should be a finite number (got NaN)"),
        ('{"texels_per_microtri": "2"}', "params.texels_per_microtri: Input should be a valid number"),
        ('{"max_array_bytes": -Infinity}', "params.max_array_bytes: Input should be a valid integer"),
    ],
)  # fmt: skip
def test_params_are_not_coerced(svc: Service, spec: dict[str, Any], params: str, needle: str) -> None:
    body = '{"kind": "omm", "inputs": {"mesh": "' + "a" * 64 + '"}, "params": ' + params + "}"
    with svc.client(WRITE) as c:
        r = c.post("/v1/jobs", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    problem = check_against_spec(spec, "POST", "/v1/jobs", r)
    assert problem["detail"].startswith(needle), problem["detail"]


def test_dmm_and_validate_params_are_not_coerced(svc: Service) -> None:
    cases = [
        ("dmm-compress", {"bary": "a" * 64}, '{"psnr": Infinity}', "params.psnr: Input should be a finite number"),
        ("dmm-compress", {"bary": "a" * 64}, '{"max_error": "3"}', "params.max_error: Input should be a valid integer"),
        ("dmm-compress", {"bary": "a" * 64}, '{"mips": "true"}', "params.mips: Input should be a valid boolean"),
        ("validate", {"bary": "a" * 64}, '{"strict": 0}', "params.strict: Input should be a valid boolean"),
    ]
    with svc.client(WRITE) as c:
        for kind, inputs, params, needle in cases:
            body = '{"kind": "' + kind + '", "inputs": ' + json.dumps(inputs) + ', "params": ' + params + "}"
            r = c.post("/v1/jobs", content=body, headers={"content-type": "application/json"})
            assert r.status_code == 422 and r.json()["detail"].startswith(needle), r.text


def test_readme_walkthrough_against_a_token_protected_server(svc: Service, tmp_path: Path) -> None:
    from .test_embedded import run_walkthrough

    (tmp_path / "no-token").mkdir()
    r, work = run_walkthrough(svc.url, tmp_path / "no-token")  # TOKEN unset: the first request is refused
    assert r.returncode != 0 and "GlassVaseFlowers.bary" not in {p.name for p in work.iterdir()}
    (tmp_path / "with-token").mkdir()
    check_readme_walkthrough(svc.url, tmp_path / "with-token", token=WRITE)
