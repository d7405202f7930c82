"""A small Python client of the /v1 API (httpx), returning the wire models.

>>> with Client("http://127.0.0.1:8000", token="...") as mb:
...     asset = mb.upload("scene.glb")
...     job = mb.wait(mb.submit("omm", {"mesh": asset.sha256}, {"level": 6}).id)
...     data = mb.artifact(job.manifest[0].sha256)
...     mb.download(job.manifest[1].sha256, "scene.bary")  # resumes a partial file
"""

from __future__ import annotations

import hashlib
import time
from os import PathLike
from pathlib import Path
from typing import Any

import httpx

from microbake.api.models import Asset, Job, JobList, Problem

__all__ = ["ApiProblem", "Client"]


class ApiProblem(RuntimeError):
    """An error answer of the API; ``problem`` holds its RFC 9457 body."""

    def __init__(self, problem: Problem) -> None:
        super().__init__(f"{problem.status} {problem.title}: {problem.detail}")
        self.problem = problem


class Client:
    def __init__(self, base_url: str, *, token: str | None = None, timeout: float = 60.0) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=base_url, headers=headers, timeout=timeout)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.http.close()

    def _check(self, r: httpx.Response) -> httpx.Response:
        if r.status_code >= 400:
            try:
                problem = Problem.model_validate(r.json())
            except ValueError:
                problem = Problem(title=r.reason_phrase, status=r.status_code, detail=r.text[:500])
            raise ApiProblem(problem)
        return r

    def upload(self, path: str | PathLike[str]) -> Asset:
        p = Path(path)
        with open(p, "rb") as f:
            r = self.http.post(
                "/v1/assets",
                params={"filename": p.name},
                content=f,
                headers={"Content-Type": "application/octet-stream"},
            )
        return Asset.model_validate(self._check(r).json())

    def submit(
        self,
        kind: str,
        inputs: dict[str, Any],
        params: dict[str, Any] | None = None,
        idempotency_key: str | None = None,
    ) -> Job:
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
        r = self.http.post("/v1/jobs", json={"kind": kind, "inputs": inputs, "params": params or {}}, headers=headers)
        return Job.model_validate(self._check(r).json())

    def job(self, job_id: str) -> Job:
        return Job.model_validate(self._check(self.http.get(f"/v1/jobs/{job_id}")).json())

    def jobs(self, **filters: Any) -> JobList:
        return JobList.model_validate(self._check(self.http.get("/v1/jobs", params=filters)).json())

    def wait(self, job_id: str, *, timeout: float = 600.0, interval: float = 0.2) -> Job:
        end = time.monotonic() + timeout
        while True:
            job = self.job(job_id)
            if job.status in ("succeeded", "failed", "canceled"):
                return job
            if time.monotonic() > end:
                raise TimeoutError(f"job {job_id} is still {job.status} after {timeout} s")
            time.sleep(interval)

    def artifact(self, sha256: str) -> bytes:
        return self._check(self.http.get(f"/v1/artifacts/{sha256}")).content

    def download(self, sha256: str, dest: str | PathLike[str], *, kind: str = "artifacts") -> Path:
        """Streams an artifact (``kind="assets"``: an asset) into the file ``dest``, through
        ``dest`` + ``.part``: a ``.part`` left by an interrupted download is resumed where it
        stops (``Range`` with ``If-Range``: the ETag is the SHA-256), so only the missing bytes
        come. The finished file is checked against ``sha256`` before it is renamed to ``dest``;
        one that does not match is removed (ValueError)."""
        p = Path(dest)
        part = p.with_name(p.name + ".part")
        have = part.stat().st_size if part.exists() else 0
        headers = {"Range": f"bytes={have}-", "If-Range": f'"{sha256}"'} if have else {}
        with self.http.stream("GET", f"/v1/{kind}/{sha256}", headers=headers) as r:
            if r.status_code != 416:  # 416: nothing past ``have`` (whole already, or too long)
                if r.status_code >= 400:
                    r.read()
                    self._check(r)
                resumed = r.status_code == 206
                if resumed and not r.headers.get("content-range", "").startswith(f"bytes {have}-"):
                    raise ValueError(f"asked for bytes {have}- of {sha256}, got {r.headers.get('content-range')}")
                with open(part, "ab" if resumed else "wb") as f:
                    for chunk in r.iter_bytes():
                        f.write(chunk)
        h = hashlib.sha256()
        with open(part, "rb") as f:
            while block := f.read(1 << 20):
                h.update(block)
        if h.hexdigest() != sha256:
            part.unlink()
            raise ValueError(f"the download of {sha256} does not hash to it (removed {part}): download it again")
        part.replace(p)
        return p

    def artifact_json(self, sha256: str, what: str) -> dict[str, Any]:
        """``what``: "validation" or "stats"."""
        data: dict[str, Any] = self._check(self.http.get(f"/v1/artifacts/{sha256}/{what}")).json()
        return data
