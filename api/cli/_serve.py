"""``microbake serve`` (API + supervised worker, embedded default) and ``microbake worker``."""

from __future__ import annotations

import ipaddress
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from microbake.api.cli._common import fail

if TYPE_CHECKING:
    from microbake.service.config import Settings

serve_app = typer.Typer()


def _loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


SUPERVISOR_PID = "MICROBAKE_SUPERVISOR_PID"


def _die_with_parent(parent: int) -> None:
    """Linux: this (worker) process gets SIGTERM when the serving process dies, however it
    dies. Set by the worker itself after exec: a ``preexec_fn`` in the multi-threaded
    serving process could deadlock the child before exec."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before the prctl: nobody would signal us
        raise SystemExit(0)


def _clean_work(settings: Settings) -> None:
    """Removes the work folders crashed runs left (none a live job holds); a failure is only
    reported: the next garbage collection tries again."""
    from microbake.service.db import Database
    from microbake.service.gc import clean_work

    try:
        n = clean_work(Database(settings.database_url), settings.data_dir / "work", settings.stale_after)
    except Exception as e:
        typer.echo(f"microbake: work folders not cleaned ({type(e).__name__}: {e})", err=True)
        return
    if n:
        typer.echo(f"microbake: removed {n} work folder(s) of earlier runs", err=True)


class Supervisor:
    """Keeps one worker process running until stopped: whatever way it exits (a crash, a
    kill, exit 0, SIGTERM), it is started again after a capped exponential backoff (0.5 s
    doubling to 10 s, back to 0.5 s once a worker has lived ``HEALTHY`` seconds)."""

    HEALTHY = 30.0
    MIN_DELAY, MAX_DELAY = 0.5, 10.0

    def __init__(self, cmd: list[str], env: dict[str, str]) -> None:
        self.cmd, self.env = cmd, dict(env, **{SUPERVISOR_PID: str(os.getpid())})
        self.proc: subprocess.Popen[bytes] | None = None
        self.lock = threading.Lock()  # a stop() never misses a worker being started
        self.stopping = threading.Event()
        self.restarts = 0
        self.last_exit: int | None = None
        self.thread = threading.Thread(target=self._loop, name="worker-supervisor", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def _loop(self) -> None:
        delay = self.MIN_DELAY
        while True:
            with self.lock:
                if self.stopping.is_set():
                    return
                started = time.monotonic()
                try:
                    self.proc = subprocess.Popen(self.cmd, env=self.env)
                except OSError as e:
                    typer.echo(f"microbake: cannot start the worker ({e})", err=True)
                    self.proc = None
            code = self.proc.wait() if self.proc is not None else None
            self.last_exit = code
            if self.stopping.is_set():
                return
            if time.monotonic() - started > self.HEALTHY:
                delay = self.MIN_DELAY
            typer.echo(f"microbake: worker exited ({code}); restarting in {delay:g} s", err=True)
            self.stopping.wait(delay)
            delay = min(self.MAX_DELAY, delay * 2)
            self.restarts += 1

    def status(self) -> dict[str, object]:
        """For /readyz: the worker process's pid, whether it runs, restarts so far."""
        p = self.proc
        alive = p is not None and p.poll() is None
        return {"pid": p.pid if p else None, "alive": alive, "restarts": self.restarts, "last_exit": self.last_exit}

    def stop(self) -> None:
        with self.lock:
            self.stopping.set()
            p = self.proc
        if p and p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


@serve_app.command("serve")
def serve_cmd(
    host: Annotated[str, typer.Option("--host", help="Address to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", help="Port (0: any free one).")] = 8000,
    data_dir: Annotated[Path | None, typer.Option("--data-dir", help="Database, blobs, broker [./microbake-data].")] = (
        None
    ),
    no_worker: Annotated[bool, typer.Option("--no-worker", help="API only, even with the embedded broker.")] = False,
) -> None:
    """Run the API; with the embedded broker (no MICROBAKE_BROKER_URL) also a supervised worker."""
    import uvicorn

    from microbake.service.app import create_app
    from microbake.service.config import load_settings
    from microbake.service.deps import services_of

    try:
        settings = load_settings({"data_dir": str(data_dir) if data_dir else None})
    except (ValueError, OSError) as e:
        fail(f"configuration: {e}", code=2)
    open_access = not settings.tokens
    if open_access and not _loopback(host):
        fail(f"no tokens configured: set MICROBAKE_TOKENS=read:TOKEN,write:TOKEN to serve on {host}", code=2)
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as e:
        fail(f"cannot listen on {host}:{port}: {e.strerror}", code=2)
    port = sock.getsockname()[1]
    try:
        app = create_app(settings, open_access=open_access, bind=(host, port))
    except Exception as e:
        fail(f"cannot start: {type(e).__name__}: {e}", code=1)
    _clean_work(settings)  # folders of runs that crashed before this start
    sup = None
    if settings.embedded_broker and not no_worker:
        env = dict(os.environ, MICROBAKE_DATA_DIR=str(settings.data_dir))
        sup = Supervisor([sys.executable, "-m", "microbake.api.cli", "worker"], env)
        services_of(app).worker_status = sup.status  # /readyz reports the process
        sup.start()
    url = f"http://{host if ':' not in host else f'[{host}]'}:{port}"
    typer.echo(f"Microbake {'(embedded worker) ' if sup else ''}serving on {url}  (data: {settings.data_dir})")
    if open_access:
        typer.echo(
            "warning: no tokens configured; the API is open to anyone who can reach this loopback address", err=True
        )
    config = uvicorn.Config(app, log_level="warning", access_log=False)
    server = uvicorn.Server(config)
    try:
        server.run(sockets=[sock])
    finally:
        if sup:
            sup.stop()


@serve_app.command("worker")
def worker_cmd(
    concurrency: Annotated[
        int | None, typer.Option("--concurrency", help="Processes [MICROBAKE_WORKER_CONCURRENCY].")
    ] = (None),
    pool: Annotated[str, typer.Option("--pool", help="prefork or solo.")] = "prefork",
) -> None:
    """Run a Celery worker for the configured broker (MICROBAKE_BROKER_URL)."""
    from microbake.service.config import load_settings
    from microbake.worker.celery_app import make_celery

    try:
        settings = load_settings()
    except (ValueError, OSError) as e:
        fail(f"configuration: {e}", code=2)
    if os.environ.get(SUPERVISOR_PID):  # started by `microbake serve`
        _die_with_parent(int(os.environ[SUPERVISOR_PID]))
    settings.data_dir.mkdir(parents=True, exist_ok=True)
    _clean_work(settings)
    import warnings

    warnings.filterwarnings("ignore", message=".*superuser privileges.*")
    app = make_celery(settings)
    n = concurrency or settings.worker_concurrency
    app.worker_main(
        [
            "--quiet",
            "worker",
            "-Q",
            "microbake",
            f"--concurrency={n}",
            f"--pool={pool}",
            "--loglevel=WARNING",
            f"--hostname=microbake-{os.getpid()}@%h",
            "--without-gossip",
            "--without-mingle",
        ]
    )


@serve_app.command("gc")
def gc_cmd(
    retention: Annotated[
        float | None, typer.Option("--retention", help="Seconds to keep [MICROBAKE_GC_RETENTION_SECONDS].", min=0)
    ] = None,
) -> None:
    """Collect garbage now: old finished jobs, unused uploads, blobs nothing references."""
    import json

    from microbake.service.config import load_settings
    from microbake.service.db import Database
    from microbake.service.gc import clean_work, collect
    from microbake.service.store import make_store

    try:
        settings = load_settings()
        db = Database(settings.database_url)
        db.migrate()
        report = collect(db, make_store(settings), settings.gc_retention_seconds if retention is None else retention)
        report["work_folders_removed"] = clean_work(db, settings.data_dir / "work", settings.stale_after)
    except (ValueError, OSError) as e:
        fail(f"gc: {e}", code=2)
    typer.echo(json.dumps(report))
