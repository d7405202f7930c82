"""Garbage collection: blobs that no job or upload references, after a retention period.

Finished jobs older than the retention go (with their artifact records); uploads not used
by any remaining job and not touched within the retention go; then every stored blob that
no asset or artifact record names, and that is older than the retention, is deleted. A
blob written moments ago by an upload or a worker is never touched (the age check).
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import delete, select

from microbake.service.db import Artifact, Asset, Database, Job, utcnow
from microbake.service.metrics import retire
from microbake.service.store import BlobStore, age

__all__ = ["collect"]


def collect(db: Database, store: BlobStore, retention_seconds: float) -> dict[str, Any]:
    cutoff = utcnow() - dt.timedelta(seconds=retention_seconds)
    with db.session() as s:
        old_jobs = s.scalars(
            select(Job.id).where(Job.status.in_(("succeeded", "failed", "canceled")), Job.finished_at < cutoff)
        ).all()
        if old_jobs:
            retire(s, old_jobs)  # what they added to /metrics' counters stays counted
            s.execute(delete(Artifact).where(Artifact.job_id.in_(old_jobs)))
            s.execute(delete(Job).where(Job.id.in_(old_jobs)))
        used: set[str] = set()
        for inputs in s.scalars(select(Job.inputs)).all():
            for v in inputs.values():
                used.update(v.values() if isinstance(v, dict) else [v])
        stale = [
            a.sha256 for a in s.scalars(select(Asset).where(Asset.last_used_at < cutoff)).all() if a.sha256 not in used
        ]
        if stale:
            s.execute(delete(Asset).where(Asset.sha256.in_(stale)))
        keep = set(s.scalars(select(Asset.sha256)).all()) | set(s.scalars(select(Artifact.sha256)).all())
    removed = []
    for sha, mtime in list(store.list()):
        if sha not in keep and age(mtime) > retention_seconds:
            store.delete(sha)
            removed.append(sha)
    return {"jobs_removed": len(old_jobs), "assets_removed": len(stale), "blobs_removed": len(removed)}
