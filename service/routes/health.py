"""GET /healthz, /readyz (DB, store, broker, free disk) and /metrics (Prometheus)."""

from __future__ import annotations

import shutil
from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse, PlainTextResponse

router = APIRouter(tags=["health"])


@router.get("/healthz", operation_id="healthz")
def healthz() -> dict[str, str]:
    """The process is up."""
    return {"status": "ok"}


@router.get("/readyz", operation_id="readyz", responses={503: {"description": "A dependency is down"}})
def readyz(request: Request) -> Response:
    """Database, store and broker answer; the data directory's disk has ``min_free_bytes`` free."""
    state = request.app.state
    checks: dict[str, Any] = {}
    probes = [("database", state.db.ping), ("store", state.store.ping), ("broker", state.broker_ping)]
    probes.append(("disk", lambda: _disk(state.settings)))
    for name, probe in probes:
        try:
            probe()
            checks[name] = "ok"
        except Exception as e:
            checks[name] = f"error: {type(e).__name__}: {e}"
    ok = all(v == "ok" for v in checks.values())
    body = {"status": "ok" if ok else "unavailable", "checks": checks}
    if ok:
        return JSONResponse(body)
    detail = "; ".join(f"{k} {v}" for k, v in checks.items() if v != "ok")
    return JSONResponse(
        {"type": "about:blank", "title": "Service unavailable", "status": 503, "detail": detail, "checks": checks},
        status_code=503,
        media_type="application/problem+json",
    )


def _disk(settings: Any) -> None:
    free = shutil.disk_usage(settings.data_dir).free
    if free < settings.min_free_bytes:
        raise OSError(
            f"the disk of {settings.data_dir} has {free} bytes free, below MICROBAKE_MIN_FREE_BYTES "
            f"({settings.min_free_bytes}); uploads and jobs fail with 507 until space is freed"
        )


@router.get("/metrics", operation_id="metrics", response_class=PlainTextResponse)
def metrics(request: Request) -> Response:
    """Jobs by state, queue depth, job durations, bake throughput, reaper and GC failures
    (Prometheus text format; counters never go down, garbage collection included)."""
    from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

    return Response(generate_latest(request.app.state.metrics.registry), media_type=CONTENT_TYPE_LATEST)
