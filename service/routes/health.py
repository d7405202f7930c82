"""GET /healthz, /readyz (DB, store, broker) and /metrics (Prometheus)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.responses import JSONResponse, PlainTextResponse
from sqlalchemy import case, func, select

from microbake.service.db import Job

router = APIRouter(tags=["health"])


@router.get("/healthz", operation_id="healthz")
def healthz() -> dict[str, str]:
    """The process is up."""
    return {"status": "ok"}


@router.get("/readyz", operation_id="readyz", responses={503: {"description": "A dependency is down"}})
def readyz(request: Request) -> Response:
    """Database, store and broker answer."""
    state = request.app.state
    checks: dict[str, Any] = {}
    for name, probe in (("database", state.db.ping), ("store", state.store.ping), ("broker", state.broker_ping)):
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


@router.get("/metrics", operation_id="metrics", response_class=PlainTextResponse)
def metrics(request: Request) -> PlainTextResponse:
    """Jobs by state, queue depth, job durations, bake throughput (Prometheus text format)."""
    db = request.app.state.db
    lines = []
    with db.session() as s:
        by_state = dict(s.execute(select(Job.status, func.count()).group_by(Job.status)).all())
        done = s.execute(
            select(Job.kind, func.count(), func.sum(Job.bake_seconds), func.sum(Job.micro_triangles))
            .where(Job.status == "succeeded")
            .group_by(Job.kind)
        ).all()
        buckets = (0.1, 0.5, 1, 2, 5, 10, 30, 60, 300, 1800)
        # one aggregate row, whatever the number of jobs: count, sum, then a count per bucket
        timed = s.execute(
            select(
                func.count(),
                func.coalesce(func.sum(Job.duration_seconds), 0.0),
                *(func.coalesce(func.sum(case((Job.duration_seconds <= b, 1), else_=0)), 0) for b in buckets),
            ).where(Job.status == "succeeded", Job.duration_seconds.is_not(None))
        ).one()
    lines.append("# HELP microbake_jobs Jobs by state.")
    lines.append("# TYPE microbake_jobs gauge")
    for st in ("queued", "running", "succeeded", "failed", "canceled"):
        lines.append(f'microbake_jobs{{state="{st}"}} {by_state.get(st, 0)}')
    lines.append("# HELP microbake_queue_depth Jobs waiting for a worker.")
    lines.append("# TYPE microbake_queue_depth gauge")
    lines.append(f"microbake_queue_depth {by_state.get('queued', 0)}")
    count, total, *in_bucket = timed
    lines.append("# HELP microbake_job_duration_seconds Wall time of succeeded jobs, start to finish.")
    lines.append("# TYPE microbake_job_duration_seconds histogram")
    for b, n in zip(buckets, in_bucket, strict=True):
        lines.append(f'microbake_job_duration_seconds_bucket{{le="{b}"}} {n}')
    lines.append(f'microbake_job_duration_seconds_bucket{{le="+Inf"}} {count}')
    lines.append(f"microbake_job_duration_seconds_sum {float(total)}")
    lines.append(f"microbake_job_duration_seconds_count {count}")
    lines.append("# HELP microbake_bake_seconds_total Seconds spent in the bakers, by job kind.")
    lines.append("# TYPE microbake_bake_seconds_total counter")
    lines.append("# HELP microbake_micro_triangles_total Micro-triangles baked, by job kind.")
    lines.append("# TYPE microbake_micro_triangles_total counter")
    for kind, _n, bake_s, mt in done:
        lines.append(f'microbake_bake_seconds_total{{kind="{kind}"}} {bake_s or 0.0}')
        lines.append(f'microbake_micro_triangles_total{{kind="{kind}"}} {mt or 0}')
    return PlainTextResponse("\n".join(lines) + "\n", media_type="text/plain; version=0.0.4")
