"""The FastAPI application: ``create_app(settings)``.

The API records jobs and enqueues ``microbake.run_job`` on the configured broker; it never
bakes. A background thread runs the reaper (re-queues jobs whose worker went silent).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import AsyncIterator
from typing import Any

from fastapi import FastAPI

from microbake import __version__
from microbake.service.body_limit import JobBodyLimit
from microbake.service.config import Settings
from microbake.service.db import Database
from microbake.service.problems import install_handlers
from microbake.service.routes import artifacts, assets, health, jobs
from microbake.service.store import make_store

__all__ = ["create_app"]

DESCRIPTION = """Bakes ray-tracing micromaps. Upload assets (content-addressed by SHA-256),
submit jobs (`omm`, `dmm-compress`, `validate`), poll them, download their artifacts.
Every error is RFC 9457 `application/problem+json`. Writes need a bearer token with
write scope, reads one with read or write scope (unless the server runs open on loopback)."""


def create_app(settings: Settings, *, open_access: bool = False, run_reaper: bool = True) -> FastAPI:
    from microbake.worker.celery_app import TASK_NAME, make_celery
    from microbake.worker.runner import reap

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
                return int(conn.default_channel.queue_declare(queue="microbake", passive=True).message_count)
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

    def reaper() -> None:
        """Re-queues jobs whose worker went silent; about once an hour, collects garbage."""
        from microbake.service.gc import collect

        last_gc = 0.0
        while not stop.wait(settings.reaper_interval):
            with contextlib.suppress(Exception):
                reap(settings, db, enqueue, queue_depth)
            if time.monotonic() - last_gc > settings.gc_interval:
                last_gc = time.monotonic()
                with contextlib.suppress(Exception):
                    collect(db, store, settings.gc_retention_seconds)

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
    state: Any = app.state
    state.settings, state.db, state.store, state.celery = settings, db, store, celery
    state.enqueue, state.broker_ping, state.open_access = enqueue, broker_ping, open_access
    state.queue_depth = queue_depth
    install_handlers(app)
    app.add_middleware(JobBodyLimit, max_bytes=settings.max_job_body_bytes)
    for r in (assets.router, jobs.router, artifacts.router, health.router):
        app.include_router(r)
    return app
