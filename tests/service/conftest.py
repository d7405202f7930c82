"""Real processes: `microbake serve` (uvicorn), `microbake worker` (Celery), redis-server."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
GVF_DIR = SHARED / "assets" / "omm" / "GlassVaseFlowers" / "glTF"
BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_http(url: str, timeout: float = 30.0, proc: subprocess.Popen[bytes] | None = None) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"process exited with {proc.returncode} before {url} answered")
        try:
            if httpx.get(url, timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise TimeoutError(f"{url} did not answer within {timeout} s")


def wait_until(check, timeout: float = 60.0, what: str = "the condition"):  # type: ignore[no-untyped-def]
    """Polls ``check()`` until it returns something truthy (which is returned); a bound, not a
    timing assertion: it fails only when the condition never comes."""
    end = time.monotonic() + timeout
    while True:
        got = check()
        if got:
            return got
        if time.monotonic() > end:
            raise TimeoutError(f"{what} did not happen within {timeout} s")
        time.sleep(0.05)


class Proc:
    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        self.f = open(log, "wb")  # noqa: SIM115 - closed in stop()
        self.p = subprocess.Popen(args, env=env, stdout=self.f, stderr=subprocess.STDOUT, start_new_session=True)

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.p.poll() is None:
            os.killpg(self.p.pid, sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.p.wait(timeout=20)
        # whatever of the group is left (a worker still shutting down) goes too
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.p.pid, signal.SIGKILL)
        self.p.wait()
        self.f.close()

    def output(self) -> str:
        self.f.flush()
        return self.log.read_text(errors="replace")


class Service:
    """One `microbake serve` (and, for a Redis broker, `microbake worker` processes)."""

    def __init__(self, tmp: Path, env: dict[str, str] | None = None, workers: int = 0) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.data = tmp / "data"
        self.env = dict(os.environ)
        self.env.update(
            {
                "MICROBAKE_DATA_DIR": str(self.data),
                "MICROBAKE_STALE_AFTER": "4",
                "MICROBAKE_REAPER_INTERVAL": "1",
                "MICROBAKE_HEARTBEAT_SECONDS": "0.5",
            }
        )
        self.env.update(env or {})
        self.api = Proc([str(BIN / "microbake"), "serve", "--port", str(self.port)], self.env, tmp / "serve.log")
        self.workers = [
            Proc([str(BIN / "microbake"), "worker"], self.env, tmp / f"worker{i}.log") for i in range(workers)
        ]
        try:
            wait_http(f"{self.url}/readyz", proc=self.api.p)
        except Exception:
            self.stop()
            raise RuntimeError(self.api.output()) from None

    def client(self, token: str | None = None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=60)

    def stop(self) -> None:
        for w in self.workers:
            w.stop()
        self.api.stop()


@pytest.fixture(scope="session")
def redis_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A redis-server of our own on a free port (never the machine's shared one)."""
    exe = shutil.which("redis-server")
    assert exe, "redis-server is missing: `make test` installs it (apt-get install redis-server)"
    port = free_port()
    d = tmp_path_factory.mktemp("redis")
    p = subprocess.Popen(
        [exe, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no", "--dir", str(d)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    import redis

    r = redis.Redis(port=port)
    for _ in range(100):
        try:
            r.ping()
            break
        except redis.ConnectionError:
            time.sleep(0.05)
    yield f"redis://127.0.0.1:{port}/0"
    p.terminate()
    p.wait(timeout=10)


@pytest.fixture(scope="session")
def gvf_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    z = tmp_path_factory.mktemp("assets") / "GlassVaseFlowers.zip"
    subprocess.run([sys.executable, "-m", "zipfile", "-c", str(z), str(GVF_DIR) + "/"], check=True)
    return z


@pytest.fixture(scope="session")
def slow_obj(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """An OBJ quad over a 4096^2 noise texture: a level-12 bake takes seconds (the contour is everywhere)."""
    from microbake import images

    d = tmp_path_factory.mktemp("slow")
    (d / "quad.obj").write_text("vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nv 0 0 0\nf 1/1 1/2 1/3\nf 1/1 1/3 1/4\n")
    rng = np.random.default_rng(5)
    a = (rng.random((4096, 4096)) * 255).astype(np.uint8)
    images.save_png(d / "noise.png", np.dstack([np.zeros((4096, 4096, 3), np.uint8), a]))
    return d / "quad.obj", d / "noise.png"


def wait_job(c: httpx.Client, job_id: str, timeout: float = 120) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        j = c.get(f"/v1/jobs/{job_id}").json()
        if j["status"] in ("succeeded", "failed", "canceled"):
            return j
        time.sleep(0.1)
    raise TimeoutError(f"job {job_id} still {j['status']} after {timeout} s")


def upload(c: httpx.Client, path: Path) -> dict:
    with open(path, "rb") as f:
        r = c.post("/v1/assets", files={"file": (path.name, f)})
    assert r.status_code in (200, 201), r.text
    return r.json()


def kill_mid_bake(c: httpx.Client, inputs: dict, params: dict) -> None:
    """Submits a slow bake, SIGKILLs the process running it mid-bake, and checks that the
    job still succeeds, once (a late duplicate delivery changes nothing)."""
    job_id = c.post("/v1/jobs", json={"kind": "omm", "inputs": inputs, "params": params}).json()["id"]
    end = time.monotonic() + 60
    while time.monotonic() < end:
        j = c.get(f"/v1/jobs/{job_id}").json()
        if j["status"] == "running" and j["stage"].startswith("baking"):
            break
        time.sleep(0.05)
    assert j["status"] == "running", j
    os.kill(int(j["worker"].rsplit(":", 1)[1]), signal.SIGKILL)  # the process running the bake
    done = wait_job(c, job_id, timeout=180)
    assert done["status"] == "succeeded" and done["attempts"] >= 2, done
    time.sleep(3)
    later = c.get(f"/v1/jobs/{job_id}").json()
    assert later["status"] == "succeeded" and later["finished_at"] == done["finished_at"]


@pytest.fixture(scope="session")
def moto_url() -> Iterator[str]:
    """A real moto S3 server on a free port."""
    port = free_port()
    p = subprocess.Popen(
        [sys.executable, "-m", "moto.server", "-p", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    for _ in range(200):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    p.terminate()
    p.wait(timeout=10)


@pytest.fixture
def postgres_url() -> Iterator[str]:
    """A database of its own on the machine's PostgreSQL (127.0.0.1:5432, trust auth), dropped
    afterwards; skipped where there is no PostgreSQL."""
    import uuid

    import psycopg

    try:
        admin = psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=postgres", autocommit=True)
    except psycopg.OperationalError:
        pytest.skip("no PostgreSQL on 127.0.0.1:5432 on this machine")
    name = f"microbake_test_{uuid.uuid4().hex[:12]}"
    with admin:
        admin.execute(f"CREATE DATABASE {name}")
        try:
            yield f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
        finally:
            admin.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")
