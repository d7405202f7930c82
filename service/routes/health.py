"""GET /healthz, /readyz (DB, store, broker, free disk) and /metrics (Prometheus)."""

from __future__ import annotations

import shutil
from typing import Any

from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse, PlainTextResponse

from microbake.service.config import Settings
from microbake.service.deps import Services, ServicesDep

router = APIRouter(tags=["health"])


@router.get("/healthz", operation_id="healthz")
def healthz() -> dict[str, str]:
    """The process is up."""
    return {"status": "ok"}


@router.get("/readyz", operation_id="readyz", responses={503: {"description": "A dependency is down"}})
def readyz(services: ServicesDep) -> Response:
    """Database, store and broker answer; the data directory's disk has ``min_free_bytes`` free."""
    state = services
    checks: dict[str, Any] = {}
    probes = [("database", state.db.ping), ("store", state.store.ping), ("broker", state.broker_ping)]
    probes.append(("disk", lambda: _disk(state.settings)))
    probes.append(("worker", lambda: _worker(state)))
    for name, probe in probes:
        try:
            probe()
            checks[name] = "ok"
        except Exception as e:
            checks[name] = f"error: {type(e).__name__}: {e}"
    ok = all(v == "ok" for v in checks.values())
    body = {"status": "ok" if ok else "unavailable", "checks": checks}
    if state.worker_status is not None:
        body["worker"] = state.worker_status()
    if ok:
        return JSONResponse(body)
    detail = "; ".join(f"{k} {v}" for k, v in checks.items() if v != "ok")
    return JSONResponse(
        {"type": "about:blank", "title": "Service unavailable", "status": 503, "detail": detail, **body},
        status_code=503,
        media_type="application/problem+json",
    )


def _disk(settings: Settings) -> None:
    free = shutil.disk_usage(settings.data_dir).free
    if free < settings.min_free_bytes:
        raise OSError(
            f"the disk of {settings.data_dir} has {free} bytes free, below MICROBAKE_MIN_FREE_BYTES "
            f"({settings.min_free_bytes}); uploads and jobs fail with 507 until space is freed"
        )


def _worker(state: Services) -> None:
    """The embedded worker's process runs (``serve``'s supervisor), and some worker consumes
    the queue: jobs sent longer than ``stale_after`` ago still queued while none is running
    means none does (a stopped, wedged or missing worker)."""
    import datetime as dt

    from sqlalchemy import func, select

    from microbake.service.db import Job, utcnow

    status = state.worker_status() if state.worker_status is not None else None
    if status is not None and not status["alive"]:
        raise RuntimeError(
            f"the worker process is not running (last exit {status['last_exit']}, "
            f"{status['restarts']} restarts); the supervisor restarts it"
        )
    settings = state.settings
    cutoff = utcnow() - dt.timedelta(seconds=settings.stale_after)
    with state.db.session() as s:
        if s.scalar(select(func.count()).select_from(Job).where(Job.status == "running")):
            return
        waiting = 0
        for beat, created, stage in s.execute(
            select(Job.heartbeat_at, Job.created_at, Job.stage).where(Job.status == "queued")
        ).all():
            sent = beat or created
            if sent is not None and sent.tzinfo is None:
                sent = sent.replace(tzinfo=dt.UTC)
            # a job waiting for its own retry (a transient fault's backoff) is not the queue's
            if sent is not None and sent < cutoff and not (stage or "").startswith("retrying after"):
                waiting += 1
    if waiting:
        who = f"the worker process (pid {status['pid']})" if status is not None else "no worker"
        raise RuntimeError(
            f"{waiting} job(s) queued longer than stale_after ({settings.stale_after:g} s) while none is "
            f"running: {who} consumes nothing"
        )


@router.get("/metrics", operation_id="metrics", response_class=PlainTextResponse)
def metrics(services: ServicesDep) -> Response:
    """Jobs by state, queue depth, job durations, bake throughput, reaper and GC failures
    (Prometheus text format; counters never go down, garbage collection included)."""
    from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

    return Response(generate_latest(services.metrics.registry), media_type=CONTENT_TYPE_LATEST)
