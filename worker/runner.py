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
import dataclasses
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
from microbake.worker.pipeline import InputLimits, JobInputError, Result, run_pipeline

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
    """Runs the job if it is this worker's to run; returns what happened (for logs).

    The phases: claim it, watch it (heartbeats, cancel, time limit) while its inputs are
    fetched and baked, store its outputs, record the result; a failure on the way is
    recorded (or re-queued, when transient) by :func:`_record_failure`."""
    me = worker_name()
    claim = _claim(job_id, settings, db, me)
    if isinstance(claim, str):
        return claim
    (settings.data_dir / "work").mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"job-{job_id}-", dir=settings.data_dir / "work"))
    watch = _Watch(job_id, settings, db, me)
    try:
        result = _bake(claim, settings, db, store, work, watch)
        watch.progress(0.95, "storing outputs")
        manifest = _store_outputs(result, store)
        return _record_success(db, claim, me, result, manifest)
    except Exception as e:
        return _record_failure(e, db, claim, me, settings, watch, work)
    finally:
        watch.stop()
        shutil.rmtree(work, ignore_errors=True)


@dataclasses.dataclass(frozen=True)
class _Claimed:
    """A job this worker now runs."""

    job_id: str
    kind: str
    inputs: dict[str, Any]
    params: dict[str, Any]
    started: dt.datetime


def _claim(job_id: str, settings: Settings, db: Database, me: str) -> _Claimed | str:
    """Marks the job running on this worker, or says why it is not this worker's to run."""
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
            return _Claimed(job_id, job.kind, dict(job.inputs), dict(job.params), started)
    except OperationalError as e:
        raise TransientError(str(e)) from e


class _Watch:
    """A running job's heartbeat thread: keeps ``heartbeat_at`` fresh with the progress,
    and cancels the bake's token when the job is canceled or passes the soft time limit."""

    def __init__(self, job_id: str, settings: Settings, db: Database, me: str) -> None:
        self.job_id, self.settings, self.db, self.me = job_id, settings, db, me
        self.token = CancelToken()  # what the native bake polls
        self.canceled, self.timed_out = threading.Event(), threading.Event()
        self._stop = threading.Event()
        self._state: dict[str, Any] = {"progress": 0.0, "stage": "fetching inputs"}
        self._deadline = time.monotonic() + settings.job_soft_time_limit
        self._thread = threading.Thread(target=self._loop, name=f"heartbeat-{job_id}", daemon=True)
        self._thread.start()

    def progress(self, p: float, stage: str) -> None:
        """The pipeline's progress callback: recorded at the next beat; raises Canceled once
        the token is."""
        self._state["progress"], self._state["stage"] = max(0.0, min(1.0, p)), stage
        if self.token.canceled:
            raise errors.Canceled("canceled")

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def _loop(self) -> None:
        check_every = min(self.settings.heartbeat_seconds, CANCEL_CHECK_SECONDS)
        next_beat = 0.0
        while not self._stop.wait(check_every):
            if time.monotonic() > self._deadline and not self.timed_out.is_set():
                self.timed_out.set()
                self.token.cancel()
            try:
                with self.db.session() as s:
                    j = s.get(Job, self.job_id)
                    if j is None or j.status == "canceled":
                        self.canceled.set()
                        self.token.cancel()
                        continue
                    if j.worker == self.me and j.status == "running" and time.monotonic() >= next_beat:
                        j.heartbeat_at = utcnow()
                        j.progress, j.stage = self._state["progress"], self._state["stage"]
                        next_beat = time.monotonic() + self.settings.heartbeat_seconds
            except OperationalError as e:  # the next beat tries again
                log.warning("job %s: heartbeat not recorded (%s)", self.job_id, e)


def _bake(claim: _Claimed, settings: Settings, db: Database, store: BlobStore, work: Path, watch: _Watch) -> Result:
    """The inputs fetched into ``work``, then the pipeline (stopped by the watch's token)."""
    files, names = _fetch(claim.inputs, db, store, work)
    params = {**claim.params, "_threads": settings.bake_threads}
    limits = InputLimits.from_settings(settings)
    result = run_pipeline(claim.kind, files, names, params, work, watch.progress, limits, watch.token)
    if watch.token.canceled:
        raise errors.Canceled("canceled")
    return result


def _store_outputs(result: Result, store: BlobStore) -> list[dict[str, Any]]:
    """Every output into the store: the manifest entries."""
    manifest = []
    for o in result.outputs:
        sha = store.put_bytes(o.data)
        manifest.append({"name": o.name, "sha256": sha, "size": len(o.data), "media_type": o.media_type})
    return manifest


def _record_success(db: Database, claim: _Claimed, me: str, result: Result, manifest: list[dict[str, Any]]) -> str:
    """The artifacts and the job's success, if the job is still this worker's (compare-and-set)."""
    with db.session() as s:
        for o, m in zip(result.outputs, manifest, strict=True):
            if s.get(Artifact, m["sha256"]) is None:
                s.add(
                    Artifact(
                        sha256=m["sha256"],
                        size=m["size"],
                        media_type=m["media_type"],
                        name=o.name,
                        job_id=claim.job_id,
                        stats=o.stats,
                        validation=o.validation,
                        valid=None if o.validation is None else bool(o.validation.get("valid")),
                    )
                )
        done = s.execute(
            update(Job)
            .where(Job.id == claim.job_id, Job.status == "running", Job.worker == me)
            .values(
                status="succeeded",
                progress=1.0,
                stage="done",
                finished_at=(finished := utcnow()),
                duration_seconds=max(0.0, (finished - claim.started).total_seconds()),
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


def _record_failure(
    e: Exception, db: Database, claim: _Claimed, me: str, settings: Settings, watch: _Watch, work: Path
) -> str:
    """What a failure makes of the job: failed with a problem, or back to queued (then it
    raises TransientError for the task's retry)."""
    job_id = claim.job_id
    time_limit = f"the bake exceeded the time limit of {settings.job_soft_time_limit} s"
    if isinstance(e, errors.Canceled):
        if watch.timed_out.is_set() and not watch.canceled.is_set():
            _finish(db, job_id, me, "failed", _problem("Time limit exceeded", time_limit, 504))
            return "timed out"
        return "canceled"
    if isinstance(e, MissingBlob):
        _finish(db, job_id, me, "failed", _problem("An input's bytes are missing from the store", str(e)))
        return "failed"
    if isinstance(e, JobInputError):
        _finish(db, job_id, me, "failed", _problem("The job's input cannot be baked", str(e)))
        return "failed"
    if isinstance(e, OSError):
        if isinstance(e, ConnectionError | TimeoutError) or e.errno in TRANSIENT_ERRNOS:
            _requeue(db, job_id, me, e)
            raise TransientError(str(e)) from e
        if e.errno in DISK_FULL_ERRNOS:
            detail = f"the worker's disk is full ({_os_error(e, work)}); free space, then retry the job"
            _finish(db, job_id, me, "failed", _problem("Insufficient storage", detail, 507))
            return "failed (disk full)"
        _finish(db, job_id, me, "failed", _problem("The job's input cannot be baked", _os_error(e, work)))
        return "failed"
    if isinstance(e, OperationalError) or _store_unreachable(e):  # transient: back to queued for the retry
        _requeue(db, job_id, me, e)
        raise TransientError(str(e)) from e
    if type(e).__name__ in ("SoftTimeLimitExceeded", "TimeLimitExceeded"):
        _finish(db, job_id, me, "failed", _problem("Time limit exceeded", time_limit, 504))
        return "timed out"
    # a bug: fail the job with what happened, keep the worker alive. The message may hold
    # server paths (issue 11, item 4): the log gets it, the problem only the exception's type
    log.error("job %s: internal error while baking", job_id, exc_info=e)
    detail = f"an unexpected {type(e).__name__} in the worker (its log has the details, job {job_id})"
    _finish(db, job_id, me, "failed", _problem("Internal error while baking", detail, 500))
    return "failed (internal)"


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
