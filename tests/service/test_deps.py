"""Routes take typed dependencies (service/deps.py): overridable, and no route reads app.state."""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from microbake.api.contract import is_sha256
from microbake.service.app import create_app
from microbake.service.config import Settings
from microbake.service.deps import get_store, services_of
from microbake.service.store import BlobStore, FileStore

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def app(tmp_path: Path):  # type: ignore[no-untyped-def]
    return create_app(Settings(data_dir=tmp_path / "data"), open_access=True, run_reaper=False)


def test_a_route_uses_the_store_it_is_given(app, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    with TestClient(app) as c:
        sha = c.post("/v1/assets", params={"filename": "a.bin"}, content=b"payload").json()["sha256"]
        real = services_of(app).store
        read: list[str] = []

        class Counting(FileStore):
            def open_chunks(self, sha256: str) -> Iterator[bytes]:
                read.append(sha256)
                return real.open_chunks(sha256)

        def counting() -> BlobStore:
            return Counting(tmp_path / "data" / "blobs")

        app.dependency_overrides[get_store] = counting
        got = c.get(f"/v1/assets/{sha}")
        assert got.status_code == 200 and got.content == b"payload" and read == [sha]


def test_open_access_and_tokens_come_from_the_services(tmp_path: Path) -> None:
    app = create_app(Settings(data_dir=tmp_path / "d", tokens="read:r1"), run_reaper=False)
    with TestClient(app) as c:
        assert c.get("/v1/jobs").status_code == 401
        assert c.get("/v1/jobs", headers={"Authorization": "Bearer r1"}).status_code == 200
        services_of(app).open_access = True
        assert c.get("/v1/jobs").status_code == 200


def test_no_route_reads_app_state() -> None:
    """Everything a route uses comes through service/deps.py."""
    for path in [*(ROOT / "service" / "routes").glob("*.py"), ROOT / "service" / "auth.py"]:
        assert "app.state" not in path.read_text(), path


def test_one_sha256_check(app) -> None:  # type: ignore[no-untyped-def]
    assert is_sha256(hashlib.sha256(b"x").hexdigest())
    for bad in ("A" * 64, "a" * 63, "a" * 65, "a" * 64 + "\n", "g" * 64, ""):
        assert not is_sha256(bad)
    with pytest.raises(ValueError, match="not a SHA-256"):
        services_of(app).store.exists("A" * 64)
    with TestClient(app) as c:
        r = c.get(f"/v1/artifacts/{'A' * 64}")
        assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
        r = c.post("/v1/jobs", json={"kind": "validate", "inputs": {"bary": "A" * 64}})
        assert r.status_code == 422  # the wire model: the same pattern
