"""The FastAPI application: ``create_app(settings)``.

The API records jobs and enqueues ``microbake.run_job`` by name on the configured broker; it
never bakes and never imports the worker (nor, through it, the native code). A background
thread runs the reaper (re-queues jobs whose worker went silent).
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import AsyncIterator

from fastapi import FastAPI

from microbake import __version__
from microbake.service.body_limit import JobBodyLimit
from microbake.service.config import Settings
from microbake.service.db import Database
from microbake.service.deps import Services
from microbake.service.guard import HostOriginGuard, host_check
from microbake.service.metrics import ServiceMetrics
from microbake.service.problems import install_handlers
from microbake.service.queue import QUEUE, TASK_NAME, make_celery
from microbake.service.reaper import reap
from microbake.service.routes import artifacts, assets, health, jobs
from microbake.service.store import make_store

__all__ = ["create_app"]

log = logging.getLogger("microbake.service")

DESCRIPTION = """Bakes ray-tracing micromaps. Upload assets (content-addressed by SHA-256),
submit jobs (`omm`, `dmm-compress`, `validate`), poll them, download their artifacts.
Every error is RFC 9457 `application/problem+json`. Writes need a bearer token with
write scope, reads one with read or write scope (unless the server runs open on loopback)."""


def create_app(
    settings: Settings,
    *,
    open_access: bool = False,
    run_reaper: bool = True,
    bind: tuple[str, int] | None = None,
) -> FastAPI:
    """``bind``: the address served (host, port), for the default ``allowed_hosts``."""
    db = Database(settings.database_url)
    db.migrate()
    store = make_store(settings)
    celery = make_celery(settings)

    def enqueue(job_id: str) -> None:
        celery.send_task(TASK_NAME, args=[job_id])

    def queue_depth() -> int:
        """Messages waiting in the broker's queue (an undeclared Redis queue is empty)."""
        with celery.connection_for_write() as conn:
            try:
                return int(conn.default_channel.queue_declare(queue=QUEUE, passive=True).message_count)
            except Exception:
                if settings.embedded_broker:
                    raise
                return 0

    def broker_ping() -> None:
        if settings.embedded_broker:
            folder = settings.broker_folder() / "queue"
            if not folder.is_dir():
                raise RuntimeError(f"broker folder {folder} is missing")
            return
        with celery.connection_for_write() as conn:
            conn.ensure_connection(max_retries=1, timeout=2)

    stop = threading.Event()
    metrics = ServiceMetrics(db)

    def reaper() -> None:
        """Re-queues jobs whose worker went silent; every ``gc_interval``, collects garbage.
        A failed pass is logged and counted (/metrics), and the next pass tries again."""
        from microbake.service.gc import clean_work, collect

        last_gc = 0.0
        while not stop.wait(settings.reaper_interval):
            try:
                reap(settings, db, enqueue, queue_depth)
            except Exception:
                metrics.reaper_failures.inc()
                log.exception("reaper pass failed")
            if time.monotonic() - last_gc > settings.gc_interval:
                last_gc = time.monotonic()
                try:
                    report = collect(db, store, settings.gc_retention_seconds)
                    report["work_folders_removed"] = clean_work(db, settings.data_dir / "work", settings.stale_after)
                    log.info("garbage collection: %s", report)
                except Exception:
                    metrics.gc_failures.inc()
                    log.exception("garbage collection failed")

    @contextlib.asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        thread = None
        if run_reaper:
            thread = threading.Thread(target=reaper, name="microbake-reaper", daemon=True)
            thread.start()
        yield
        stop.set()
        if thread:
            thread.join(timeout=5)

    app = FastAPI(
        title="Microbake",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        servers=[{"url": "/"}],
    )
    app.state.services = Services(
        settings=settings,
        db=db,
        store=store,
        metrics=metrics,
        enqueue=enqueue,
        broker_ping=broker_ping,
        queue_depth=queue_depth,
        open_access=open_access,
    )
    install_handlers(app)
    app.add_middleware(JobBodyLimit, max_bytes=settings.max_job_body_bytes)
    _install_disk_full_handlers(app)
    if settings.cors_origins:
        from starlette.middleware.cors import CORSMiddleware

        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(settings.cors_origins),
            allow_methods=["GET", "HEAD", "POST"],
            allow_headers=["Authorization", "Content-Type", "Idempotency-Key"],
            expose_headers=["Location", "Retry-After"],
        )
    app.add_middleware(
        HostOriginGuard,
        allowed_hosts=host_check(settings.allowed_hosts, bind),
        cors_origins=frozenset(settings.cors_origins),
    )  # added last: it runs first
    for r in (assets.router, jobs.router, artifacts.router, health.router):
        app.include_router(r)
    return app


def _install_disk_full_handlers(app: FastAPI) -> None:
    """A full disk (an OSError ENOSPC/EDQUOT, the database saying so) anywhere is a 507
    problem; any other OSError or database error is the 500 problem, answered here rather
    than re-raised to the server (which would cut the connection mid-request)."""
    from fastapi import Request
    from fastapi.responses import JSONResponse
    from sqlalchemy.exc import OperationalError

    from microbake.service.problems import problem_response
    from microbake.service.store import is_disk_full

    async def handler(request: Request, e: Exception) -> JSONResponse:
        if is_disk_full(e):
            detail = f"the server's disk is full ({e}); nothing was stored: free space on the server, then try again"
            return problem_response(507, detail, instance=request.url.path)
        log.error("%s %s failed", request.method, request.url.path, exc_info=e)
        return problem_response(500, f"unexpected {type(e).__name__}; see the server log", instance=request.url.path)

    app.add_exception_handler(OSError, handler)
    app.add_exception_handler(OperationalError, handler)
