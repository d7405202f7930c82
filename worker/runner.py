"""One job's run: claim it, fetch its inputs, run the pipeline, store the outputs, record.

Idempotent: a finished or canceled job is left alone; a job another worker holds (fresh
heartbeat) is left to it; the final write is a compare-and-set on (status running, this
worker), so a job succeeds once even when its message is delivered twice. While the
pipeline runs, a heartbeat thread keeps ``heartbeat_at`` fresh and notices a cancel or the
soft time limit: it cancels the bake's token, which the native loops poll, so the worker is
free again within a fraction of a second instead of when the bake would have ended.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import errno
import logging
import os
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from sqlalchemy import update
from sqlalchemy.exc import OperationalError

from microbake import errors
from microbake.cancel import CancelToken
from microbake.service.config import Settings
from microbake.service.db import Artifact, Asset, Database, Job, utcnow
from microbake.service.store import BlobStore, IntegrityError, copy_to
from microbake.worker.pipeline import InputLimits, JobInputError, run_pipeline

__all__ = ["TransientError", "run_job", "worker_name"]

log = logging.getLogger("microbake.worker")


class TransientError(RuntimeError):
    """A fault worth retrying (database busy, store unreachable)."""


class MissingBlob(JobInputError):
    """An input's record exists but the store has lost (or corrupted) its bytes."""


# Retried (bounded): the machine may recover. ENOSPC/EDQUOT fail the job (507); any other
# OSError while handling the inputs comes from the inputs themselves (a name too long, a
# path that cannot exist) and fails the job at once (422): retrying cannot change it.
TRANSIENT_ERRNOS = frozenset(
    {errno.EAGAIN, errno.EINTR, errno.EMFILE, errno.ENFILE, errno.ENOMEM, errno.EBUSY, errno.EIO, errno.ETIMEDOUT}
)
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})
TRANSIENT_RETRIES = 5  # the Celery task's max_retries: transient faults fail the job after these
CANCEL_CHECK_SECONDS = 0.25  # how often a running job looks for a cancel (heartbeats stay at their interval)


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
            if job.attempts >= settings.max_attempts + TRANSIENT_RETRIES:  # however it got here again
                job.status, job.finished_at, job.stage = "failed", now, "failed"
                job.error = _problem("Gave up", f"the job was tried {job.attempts} times; last: {job.stage}", 503)
                return "gave up"
            job.status, job.worker, job.attempts = "running", me, job.attempts + 1
            job.started_at = job.started_at or now
            started = _aware(job.started_at) or now
            job.heartbeat_at, job.progress, job.stage = now, 0.0, "fetching inputs"
            kind, inputs, params = job.kind, dict(job.inputs), dict(job.params)
    except OperationalError as e:
        raise TransientError(str(e)) from e

    stop = threading.Event()
    canceled, timed_out = threading.Event(), threading.Event()
    token = CancelToken()  # what the native bake polls
    state: dict[str, Any] = {"progress": 0.0, "stage": "fetching inputs"}
    deadline = time.monotonic() + settings.job_soft_time_limit
    check_every = min(settings.heartbeat_seconds, CANCEL_CHECK_SECONDS)

    def beat_loop() -> None:
        next_beat = 0.0
        while not stop.wait(check_every):
            if time.monotonic() > deadline and not timed_out.is_set():
                timed_out.set()
                token.cancel()
            try:
                with db.session() as s:
                    j = s.get(Job, job_id)
                    if j is None or j.status == "canceled":
                        canceled.set()
                        token.cancel()
                        continue
                    if j.worker == me and j.status == "running" and time.monotonic() >= next_beat:
                        j.heartbeat_at = utcnow()
                        j.progress, j.stage = state["progress"], state["stage"]
                        next_beat = time.monotonic() + settings.heartbeat_seconds
            except OperationalError as e:  # the next beat tries again
                log.warning("job %s: heartbeat not recorded (%s)", job_id, e)

    def progress(p: float, stage: str) -> None:
        state["progress"], state["stage"] = max(0.0, min(1.0, p)), stage
        if token.canceled:
            raise errors.Canceled("canceled")

    beater = threading.Thread(target=beat_loop, name=f"heartbeat-{job_id}", daemon=True)
    beater.start()
    (settings.data_dir / "work").mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"job-{job_id}-", dir=settings.data_dir / "work"))
    try:
        files, names = _fetch(inputs, db, store, work)
        params["_threads"] = settings.bake_threads
        limits = InputLimits.from_settings(settings)
        result = run_pipeline(kind, files, names, params, work, progress, limits, token)
        if token.canceled:
            raise errors.Canceled("canceled")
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
    except errors.Canceled:
        if timed_out.is_set() and not canceled.is_set():
            detail = f"the bake exceeded the time limit of {settings.job_soft_time_limit} s"
            _finish(db, job_id, me, "failed", _problem("Time limit exceeded", detail, 504))
            return "timed out"
        return "canceled"
    except MissingBlob as e:
        _finish(db, job_id, me, "failed", _problem("An input's bytes are missing from the store", str(e)))
        return "failed"
    except JobInputError as e:
        _finish(db, job_id, me, "failed", _problem("The job's input cannot be baked", str(e)))
        return "failed"
    except OSError as e:
        if isinstance(e, ConnectionError | TimeoutError) or e.errno in TRANSIENT_ERRNOS:
            _requeue(db, job_id, me, e)
            raise TransientError(str(e)) from e
        if e.errno in DISK_FULL_ERRNOS:
            detail = f"the worker's disk is full ({_os_error(e, work)}); free space, then retry the job"
            _finish(db, job_id, me, "failed", _problem("Insufficient storage", detail, 507))
            return "failed (disk full)"
        _finish(db, job_id, me, "failed", _problem("The job's input cannot be baked", _os_error(e, work)))
        return "failed"
    except OperationalError as e:  # the database: transient, back to queued for the retry
        _requeue(db, job_id, me, e)
        raise TransientError(str(e)) from e
    except Exception as e:  # a bug: fail the job with what happened, keep the worker alive
        if _store_unreachable(e):
            _requeue(db, job_id, me, e)
            raise TransientError(str(e)) from e
        if type(e).__name__ in ("SoftTimeLimitExceeded", "TimeLimitExceeded"):
            detail = f"the bake exceeded the time limit of {settings.job_soft_time_limit} s"
            _finish(db, job_id, me, "failed", _problem("Time limit exceeded", detail, 504))
            return "timed out"
        # the message may hold server paths (issue 11, item 4): the log gets it, the problem
        # only the exception's type
        log.exception("job %s: internal error while baking", job_id)
        detail = f"an unexpected {type(e).__name__} in the worker (its log has the details, job {job_id})"
        _finish(db, job_id, me, "failed", _problem("Internal error while baking", detail, 500))
        return "failed (internal)"
    finally:
        stop.set()
        beater.join(timeout=5)
        shutil.rmtree(work, ignore_errors=True)


def _os_error(e: OSError, work: Path) -> str:
    """What failed, with paths relative to the work folder (and shortened)."""
    name = ""
    if e.filename is not None:
        name = os.fsdecode(e.filename)
        with contextlib.suppress(ValueError):
            name = str(Path(name).relative_to(work))
        name = f": {name[:120]}{'...' if len(name) > 120 else ''}"
    return f"{e.strerror or type(e).__name__}{name}"


def _store_unreachable(e: BaseException) -> bool:
    """S3 (botocore) could not be reached or answered a server error: worth retrying."""
    try:
        from botocore.exceptions import BotoCoreError, ClientError
    except ImportError:
        return False
    if isinstance(e, ClientError):
        return int(e.response.get("ResponseMetadata", {}).get("HTTPStatusCode", 0)) >= 500
    return isinstance(e, BotoCoreError)


def _requeue(db: Database, job_id: str, me: str, e: BaseException) -> None:
    with db.session() as s:
        s.execute(
            update(Job)
            .where(Job.id == job_id, Job.worker == me, Job.status == "running")
            .values(status="queued", stage=f"retrying after: {e}"[:256], worker=None)
        )


def give_up(db: Database, job_id: str, reason: str) -> None:
    """A transient fault outlasted its retries: the job fails (503) instead of waiting."""
    with db.session() as s:
        s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == "queued")
            .values(
                status="failed",
                stage="failed",
                finished_at=utcnow(),
                error=_problem("Gave up", f"a transient fault outlasted {TRANSIENT_RETRIES} retries: {reason}", 503),
            )
        )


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
        if not store.exists(sha):
            raise MissingBlob(
                f"input {role}: the bytes of asset {sha} ({names[role]}) are missing from the store; "
                "upload the same file again (POST /v1/assets repairs the store), then retry the job"
            )
        dst = work / f"in{i}"
        try:
            with open(dst, "wb") as f:
                copy_to(store, sha, f)
        except IntegrityError:
            raise MissingBlob(
                f"input {role}: the stored bytes of asset {sha} ({names[role]}) are corrupt; "
                "upload the same file again, then retry the job"
            ) from None
        files[role] = dst
    return files, names
