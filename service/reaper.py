"""The reaper (run by the API process): jobs whose worker went silent are sent again.

It reads the jobs table only and sends by task name through the broker; whatever a
worker does with a job it learns from the same table (heartbeats, status).
"""

from __future__ import annotations

import datetime as dt
import logging
from collections.abc import Callable

from microbake.service.config import Settings
from microbake.service.db import Database, Job, aware, utcnow

__all__ = ["reap"]

log = logging.getLogger("microbake.service")


def reap(
    settings: Settings, db: Database, enqueue: Callable[[str], None], queue_depth: Callable[[], int] | None = None
) -> list[str]:
    """Re-queues running jobs whose heartbeat went stale (their worker died) and fails those
    that ran out of attempts; when the broker's queue is empty, re-sends queued jobs that
    have waited longer than ``stale_after`` (their message was lost). ``heartbeat_at`` of a
    queued job is when it was last sent. Returns the ids it sent again."""
    cutoff = utcnow() - dt.timedelta(seconds=settings.stale_after)
    requeued = []
    depth = None
    if queue_depth is not None:
        try:
            depth = int(queue_depth())
        except Exception as e:  # the broker is down: nothing is re-sent until it answers
            log.warning("reaper: the broker's queue depth is unknown (%s: %s)", type(e).__name__, e)
    with db.session() as s:
        if depth == 0:
            for job in s.query(Job).filter(Job.status == "queued").all():
                sent = aware(job.heartbeat_at) or aware(job.created_at)
                if sent is not None and sent < cutoff:
                    job.heartbeat_at, job.stage = utcnow(), "sent again (the broker had lost its message)"
                    requeued.append(job.id)
        for job in s.query(Job).filter(Job.status == "running").all():
            beat = aware(job.heartbeat_at)
            if beat is None or beat >= cutoff:
                continue
            if job.attempts >= settings.max_attempts:
                job.status, job.finished_at, job.stage = "failed", utcnow(), "failed"
                detail = f"the job's worker stopped {job.attempts} times; giving up"
                job.error = {"type": "about:blank", "title": "Worker lost", "status": 500, "detail": detail}
                continue
            job.status, job.worker, job.stage = "queued", None, f"re-queued after worker {job.worker} went silent"
            job.heartbeat_at = utcnow()
            requeued.append(job.id)
    for job_id in requeued:
        enqueue(job_id)
    return requeued
