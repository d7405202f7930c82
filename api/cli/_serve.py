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


def _die_with_parent() -> None:
    """Linux: the worker gets SIGTERM when the serving process dies, however it dies."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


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
    """Keeps one worker process running (restarted when it exits) until stopped."""

    def __init__(self, cmd: list[str], env: dict[str, str]) -> None:
        self.cmd, self.env = cmd, env
        self.proc: subprocess.Popen[bytes] | None = None
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._loop, name="worker-supervisor", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def _loop(self) -> None:
        delay = 0.5
        while not self.stopping.is_set():
            started = time.monotonic()
            self.proc = subprocess.Popen(self.cmd, env=self.env, preexec_fn=_die_with_parent)
            code = self.proc.wait()
            # a worker asked to stop (SIGTERM/SIGINT, e.g. to the whole process group) is not
            # restarted; a crash or a kill is
            if self.stopping.is_set() or code in (0, -signal.SIGTERM, -signal.SIGINT):
                return
            typer.echo(f"microbake: worker exited ({code}); restarting", err=True)
            delay = 0.5 if time.monotonic() - started > 30 else min(10.0, delay * 2)
            self.stopping.wait(delay)

    def stop(self) -> None:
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
