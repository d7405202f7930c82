"""The embedded service on PostgreSQL: what PostgreSQL refuses to store (NUL in text,
strings longer than their column) is a 4xx problem before anything is stored."""

from __future__ import annotations

from pathlib import Path

import pytest

from .conftest import Service

PROBLEM = "application/problem+json"


@pytest.fixture
def svc(tmp_path: Path, postgres_url: str):
    s = Service(tmp_path, env={"MICROBAKE_DATABASE_URL": postgres_url})
    yield s
    s.stop()


def _blobs(svc: Service) -> list[Path]:
    return [p for p in (svc.data / "blobs").rglob("*") if p.is_file() and ".tmp" not in p.parts]


def test_unstorable_names_and_ids_are_problems_and_leave_no_blob(svc: Service) -> None:
    with svc.client() as c:
        for name in ("a\x00b.bin", "n" * 513 + ".bin", "line\nbreak.bin"):
            r = c.post("/v1/assets", params={"filename": name}, content=b"raw bytes")
            assert r.status_code == 422 and r.headers["content-type"] == PROBLEM, r.text
            assert "file name" in r.json()["detail"]
            body = (
                b'--b0\r\nContent-Disposition: form-data; name="file"; filename="'
                + name.encode()
                + b'"\r\n\r\nmultipart bytes\r\n--b0--\r\n'
            )  # by hand: httpx would percent-encode the name
            r = c.post("/v1/assets", content=body, headers={"content-type": "multipart/form-data; boundary=b0"})
            assert r.status_code == 422 and r.headers["content-type"] == PROBLEM, r.text
        assert _blobs(svc) == [] and list((svc.data / "tmp").glob("*")) == []
        longest = "n" * 508 + ".bin"
        r = c.post("/v1/assets", params={"filename": longest}, content=b"raw bytes")
        assert r.status_code == 201 and r.json()["filename"] == longest
        for path in ("/v1/jobs/a%00b", "/v1/jobs/" + "x" * 40):
            r = c.get(path)
            assert r.status_code == 404 and r.headers["content-type"] == PROBLEM, r.text
            for op in ("cancel", "retry"):
                r = c.post(f"{path}/{op}")
                assert r.status_code == 404 and r.headers["content-type"] == PROBLEM, r.text
        import base64

        cursor = base64.urlsafe_b64encode(b"2026-01-01T00:00:00+00:00|a\x00b").decode()
        r = c.get("/v1/jobs", params={"cursor": cursor})
        assert r.status_code == 422 and "cursor" in r.json()["detail"], r.text
