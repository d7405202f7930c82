"""Garbage collection: blobs that no job or upload references, after a retention period.

Finished jobs older than the retention go (with the artifact records they own, unless a
remaining job's manifest lists the same sha: that job becomes the owner); uploads not used
by any remaining job and not touched within the retention go; then every stored blob that
no asset or artifact record and no remaining job names, and that is older than the
retention, is deleted. A blob written or stored again moments ago by an upload or a worker
is never touched (the age check: storing bytes that are already there refreshes their date).

``clean_work`` removes the job work folders (``data_dir/work/job-<id>-*``) that crashed or
killed runs left behind: every folder that no running job with a fresh heartbeat holds
(a job whose worker went silent holds none) and that is older than a grace period (a
folder a worker has just made for the job it has just claimed is never touched).
"""

from __future__ import annotations

import datetime as dt
import shutil
import time
from pathlib import Path
from typing import Any

from sqlalchemy import delete, select

from microbake.service.db import Artifact, Asset, Database, Job, utcnow
from microbake.service.metrics import retire
from microbake.service.store import BlobStore, age

__all__ = ["clean_work", "collect"]


def clean_work(db: Database, work_dir: Path, stale_after: float, grace: float | None = None) -> int:
    """Removes the work folders no live run holds, older than ``grace`` seconds (default
    ``stale_after``); returns how many went."""
    if not work_dir.is_dir():
        return 0
    grace = stale_after if grace is None else grace
    cutoff = utcnow() - dt.timedelta(seconds=stale_after)
    with db.session() as s:
        live = {
            job_id
            for job_id, beat in s.execute(select(Job.id, Job.heartbeat_at).where(Job.status == "running")).all()
            if beat is not None and (beat.replace(tzinfo=dt.UTC) if beat.tzinfo is None else beat) >= cutoff
        }
    removed = 0
    for d in work_dir.iterdir():
        # job-<id>-<mkdtemp suffix>: the suffix has no "-"
        job_id = d.name[4:].rsplit("-", 1)[0] if d.name.startswith("job-") else None
        if job_id in live:
            continue
        try:
            if time.time() - d.lstat().st_mtime <= grace:
                continue
        except FileNotFoundError:
            continue
        if d.is_dir() and not d.is_symlink():
            shutil.rmtree(d, ignore_errors=True)
        else:
            d.unlink(missing_ok=True)
        removed += 1
    return removed


def collect(db: Database, store: BlobStore, retention_seconds: float) -> dict[str, Any]:
    cutoff = utcnow() - dt.timedelta(seconds=retention_seconds)
    with db.session() as s:
        old_jobs = s.scalars(
            select(Job.id).where(Job.status.in_(("succeeded", "failed", "canceled")), Job.finished_at < cutoff)
        ).all()
        gone = set(old_jobs)
        # every sha a remaining job names: its inputs and its manifest (an artifact row exists
        # once per sha, owned by the first job that stored it, so a later job with the same
        # output lists a row another job owns)
        used: set[str] = set()
        listed: dict[str, str] = {}  # sha -> a remaining job whose manifest names it
        for job_id, inputs, manifest in s.execute(select(Job.id, Job.inputs, Job.manifest)).all():
            if job_id in gone:
                continue
            for v in inputs.values():
                used.update(v.values() if isinstance(v, dict) else [v])
            for m in manifest or []:
                listed.setdefault(m["sha256"], job_id)
        if old_jobs:
            retire(s, old_jobs)  # what they added to /metrics' counters stays counted
            for a in s.scalars(select(Artifact).where(Artifact.job_id.in_(old_jobs))).all():
                if a.sha256 in listed:  # still listed by a live job: it becomes the owner
                    a.job_id = listed[a.sha256]
            s.flush()
            s.execute(delete(Artifact).where(Artifact.job_id.in_(old_jobs)))
            s.execute(delete(Job).where(Job.id.in_(old_jobs)))
        stale = [
            a.sha256 for a in s.scalars(select(Asset).where(Asset.last_used_at < cutoff)).all() if a.sha256 not in used
        ]
        if stale:
            s.execute(delete(Asset).where(Asset.sha256.in_(stale)))
        keep = set(s.scalars(select(Asset.sha256)).all()) | set(s.scalars(select(Artifact.sha256)).all())
        keep |= used | set(listed)
    removed = []
    for sha, mtime in list(store.list()):
        if sha in keep or age(mtime) <= retention_seconds:
            continue
        with db.session() as s:  # recorded since the pass above (an upload or a job just now)?
            if s.get(Asset, sha) is not None or s.get(Artifact, sha) is not None:
                continue
        store.delete(sha)
        removed.append(sha)
    return {"jobs_removed": len(old_jobs), "assets_removed": len(stale), "blobs_removed": len(removed)}
