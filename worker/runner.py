"""One job's run: claim it, fetch its inputs, run the pipeline, store the outputs, record.

Idempotent: a finished or canceled job is left alone; a job another worker holds (fresh
heartbeat) is left to it; the final write is a compare-and-set on (status running, this
worker), so a job succeeds once even when its message is delivered twice. While the
pipeline runs, a heartbeat thread keeps ``heartbeat_at`` fresh and notices a cancel.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import os
import shutil
import socket
import tempfile
import threading
import traceback
from pathlib import Path
from typing import Any

from sqlalchemy import update
from sqlalchemy.exc import OperationalError

from microbake.service.config import Settings
from microbake.service.db import Artifact, Asset, Database, Job, utcnow
from microbake.service.store import BlobStore, copy_to
from microbake.worker.pipeline import InputLimits, JobInputError, run_pipeline

__all__ = ["Canceled", "TransientError", "run_job", "worker_name"]


class TransientError(RuntimeError):
    """A fault worth retrying (database busy, store unreachable)."""


class Canceled(RuntimeError):
    pass


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _aware(t: dt.datetime | None) -> dt.datetime | None:
    return t.replace(tzinfo=dt.UTC) if t is not None and t.tzinfo is None else t


def _problem(title: str, detail: str, status: int = 422, type_: str = "about:blank") -> dict[str, Any]:
    return {"type": type_, "title": title, "status": status, "detail": detail}


def run_job(job_id: str, settings: Settings, db: Database, store: BlobStore) -> str:
    """Runs the job if it is this worker's to run; returns what happened (for logs)."""
    me = worker_name()
    now = utcnow()
    try:
        with db.session() as s:
            job = s.get(Job, job_id, with_for_update=True)
            if job is None:
                return "unknown job"
            if job.status in ("succeeded", "failed", "canceled"):
                return f"already {job.status}"
            beat = _aware(job.heartbeat_at)
            fresh = beat is not None and (now - beat).total_seconds() < settings.stale_after
            if job.status == "running" and job.worker != me and fresh:
                return "held by another worker"
            job.status, job.worker, job.attempts = "running", me, job.attempts + 1
            job.started_at = job.started_at or now
            started = _aware(job.started_at) or now
            job.heartbeat_at, job.progress, job.stage = now, 0.0, "fetching inputs"
            kind, inputs, params = job.kind, dict(job.inputs), dict(job.params)
    except OperationalError as e:
        raise TransientError(str(e)) from e

    stop = threading.Event()
    canceled = threading.Event()
    state: dict[str, Any] = {"progress": 0.0, "stage": "fetching inputs"}

    def beat_loop() -> None:
        while not stop.wait(settings.heartbeat_seconds):
            try:
                with db.session() as s:
                    j = s.get(Job, job_id)
                    if j is None or j.status == "canceled":
                        canceled.set()
                        continue
                    if j.worker == me and j.status == "running":
                        j.heartbeat_at = utcnow()
                        j.progress, j.stage = state["progress"], state["stage"]
            except OperationalError:
                pass  # the next beat tries again

    def progress(p: float, stage: str) -> None:
        state["progress"], state["stage"] = max(0.0, min(1.0, p)), stage
        if canceled.is_set():
            raise Canceled()

    beater = threading.Thread(target=beat_loop, name=f"heartbeat-{job_id}", daemon=True)
    beater.start()
    (settings.data_dir / "work").mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"job-{job_id}-", dir=settings.data_dir / "work"))
    try:
        files, names = _fetch(inputs, db, store, work)
        params["_threads"] = settings.bake_threads
        limits = InputLimits(
            settings.max_unpacked_bytes, settings.max_zip_members, settings.max_image_pixels, settings.max_triangles
        )
        result = run_pipeline(kind, files, names, params, work, progress, limits)
        if canceled.is_set():
            raise Canceled()
        progress(0.95, "storing outputs")
        manifest = []
        for o in result.outputs:
            sha = store.put_bytes(o.data)
            manifest.append({"name": o.name, "sha256": sha, "size": len(o.data), "media_type": o.media_type})
        with db.session() as s:
            for o, m in zip(result.outputs, manifest, strict=True):
                if s.get(Artifact, m["sha256"]) is None:
                    s.add(
                        Artifact(
                            sha256=m["sha256"],
                            size=m["size"],
                            media_type=m["media_type"],
                            name=o.name,
                            job_id=job_id,
                            stats=o.stats,
                            validation=o.validation,
                            valid=None if o.validation is None else bool(o.validation.get("valid")),
                        )
                    )
            done = s.execute(
                update(Job)
                .where(Job.id == job_id, Job.status == "running", Job.worker == me)
                .values(
                    status="succeeded",
                    progress=1.0,
                    stage="done",
                    finished_at=(finished := utcnow()),
                    duration_seconds=max(0.0, (finished - started).total_seconds()),
                    manifest=manifest,
                    stats=result.stats,
                    validation=result.validation,
                    error=None,
                    bake_seconds=result.bake_seconds,
                    micro_triangles=result.micro_triangles,
                )
            )
            if done.rowcount != 1:  # type: ignore[attr-defined]
                s.rollback()
                return "lost the job to another worker or a cancel"
        return "succeeded"
    except Canceled:
        return "canceled"
    except JobInputError as e:
        _finish(db, job_id, me, "failed", _problem("The job's input cannot be baked", str(e)))
        return "failed"
    except (OperationalError, OSError, ConnectionError) as e:
        # transient: back to queued for the retry
        with db.session() as s:
            s.execute(
                update(Job)
                .where(Job.id == job_id, Job.worker == me, Job.status == "running")
                .values(status="queued", stage=f"retrying after: {e}", worker=None)
            )
        raise TransientError(str(e)) from e
    except Exception as e:  # a bug: fail the job with what happened, keep the worker alive
        if type(e).__name__ in ("SoftTimeLimitExceeded", "TimeLimitExceeded"):
            detail = f"the bake exceeded the time limit of {settings.job_soft_time_limit} s"
            _finish(db, job_id, me, "failed", _problem("Time limit exceeded", detail, 504))
            return "timed out"
        tb = traceback.format_exception_only(type(e), e)[-1].strip()
        _finish(db, job_id, me, "failed", _problem("Internal error while baking", tb, 500))
        return "failed (internal)"
    finally:
        stop.set()
        beater.join(timeout=5)
        shutil.rmtree(work, ignore_errors=True)


def _finish(db: Database, job_id: str, me: str, status: str, problem: dict[str, Any]) -> None:
    with db.session() as s:
        s.execute(
            update(Job)
            .where(Job.id == job_id, Job.worker == me, Job.status == "running")
            .values(status=status, error=problem, finished_at=utcnow(), stage=status)
        )


def _fetch(
    inputs: dict[str, Any], db: Database, store: BlobStore, work: Path
) -> tuple[dict[str, Path], dict[str, str]]:
    """Copies every input blob into the work folder: role -> path, role -> file name."""
    files: dict[str, Path] = {}
    names: dict[str, str] = {}
    wanted: list[tuple[str, str]] = []
    for role, value in inputs.items():
        if isinstance(value, dict):
            wanted += [(f"files/{rel}", sha) for rel, sha in value.items()]
        else:
            wanted.append((role, value))
    with db.session() as s:
        for role, sha in wanted:
            a = s.get(Asset, sha)
            if a is None:
                raise JobInputError(f"input {role}: no asset {sha}")
            names[role] = a.filename
            a.last_used_at = utcnow()
    for i, (role, sha) in enumerate(wanted):
        dst = work / f"in{i}"
        with open(dst, "wb") as f:
            copy_to(store, sha, f)
        files[role] = dst
    return files, names


def reap(settings: Settings, db: Database, enqueue: Any, queue_depth: Any = None) -> list[str]:
    """Re-queues running jobs whose heartbeat went stale (their worker died) and fails those
    that ran out of attempts; when the broker's queue is empty, re-sends queued jobs that
    have waited longer than ``stale_after`` (their message was lost). ``heartbeat_at`` of a
    queued job is when it was last sent. Returns the ids it sent again."""
    cutoff = utcnow() - dt.timedelta(seconds=settings.stale_after)
    requeued = []
    depth = None
    if queue_depth is not None:
        with contextlib.suppress(Exception):
            depth = int(queue_depth())
    with db.session() as s:
        if depth == 0:
            for job in s.query(Job).filter(Job.status == "queued").all():
                sent = _aware(job.heartbeat_at) or _aware(job.created_at)
                if sent is not None and sent < cutoff:
                    job.heartbeat_at, job.stage = utcnow(), "sent again (the broker had lost its message)"
                    requeued.append(job.id)
        for job in s.query(Job).filter(Job.status == "running").all():
            beat = _aware(job.heartbeat_at)
            if beat is None or beat >= cutoff:
                continue
            if job.attempts >= settings.max_attempts:
                job.status, job.finished_at, job.stage = "failed", utcnow(), "failed"
                job.error = _problem("Worker lost", f"the job's worker stopped {job.attempts} times; giving up", 500)
                continue
            job.status, job.worker, job.stage = "queued", None, f"re-queued after worker {job.worker} went silent"
            job.heartbeat_at = utcnow()
            requeued.append(job.id)
    for job_id in requeued:
        enqueue(job_id)
    return requeued
