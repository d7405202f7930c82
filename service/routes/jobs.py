"""POST/GET /v1/jobs, GET /v1/jobs/{id}, cancel and retry."""

from __future__ import annotations

import base64
import hashlib
import json
import logging
import uuid
from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, Query, Response
from pydantic import ValidationError
from sqlalchemy import delete, func, select
from sqlalchemy.exc import IntegrityError

from microbake.api.contract import BAKER_VERSION
from microbake.api.models import Job, JobCreate, JobList, JobStatus, normalise_params
from microbake.service.auth import require
from microbake.service.db import Asset, Database, aware, utcnow
from microbake.service.db import Job as JobRow
from microbake.service.deps import DbDep, Services, ServicesDep
from microbake.service.problems import ApiError

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])
log = logging.getLogger("microbake.service")

_ROLES = {"omm": {"mesh", "texture", "files"}, "dmm-compress": {"bary", "mesh"}, "validate": {"bary", "mesh"}}


def to_model(row: JobRow, cached: bool = False) -> Job:
    return Job.model_validate(
        {
            "id": row.id, "kind": row.kind, "status": row.status, "cached": cached, "progress": row.progress,
            "stage": row.stage, "inputs": row.inputs, "params": row.params, "attempts": row.attempts,
            "worker": row.worker, "created_at": aware(row.created_at), "started_at": aware(row.started_at),
            "finished_at": aware(row.finished_at), "manifest": row.manifest or [], "stats": row.stats,
            "bake_seconds": row.bake_seconds,
            "validation": row.validation, "error": row.error,
        }
    )  # fmt: skip


def _cache_key(kind: str, inputs: dict[str, Any], params: dict[str, Any]) -> str:
    blob = json.dumps({"kind": kind, "inputs": inputs, "params": params, "version": BAKER_VERSION}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


@router.post(
    "",
    operation_id="create_job",
    status_code=202,
    response_model=Job,
    responses={
        200: {"model": Job, "description": "A cached result or the job of a repeated Idempotency-Key"},
        404: {"description": "An input asset does not exist"},
        503: {"description": "The broker is unreachable: nothing was recorded (Retry-After)"},
    },
    dependencies=[Depends(require("write"))],
)
def create_job(
    services: ServicesDep,
    response: Response,
    body: JobCreate,
    idempotency_key: Annotated[str | None, Header(max_length=256)] = None,
) -> Job:
    """Queues a bake. An identical finished request (inputs, normalised params, baker
    version) answers at once with that job (``cached: true``); a repeated Idempotency-Key
    answers with the first job."""
    db = services.db
    if idempotency_key:
        with db.session() as s:
            row = s.scalars(select(JobRow).where(JobRow.idempotency_key == idempotency_key)).first()
            if row is not None:
                response.status_code = 200
                return to_model(row)
    unknown = set(body.inputs) - _ROLES[body.kind]
    if unknown:
        raise ApiError(422, f"{body.kind} jobs take inputs {sorted(_ROLES[body.kind])}, not {sorted(unknown)}")
    try:
        params = normalise_params(body.kind, body.params)
    except ValidationError as e:
        err = e.errors()[0]
        where = ".".join(str(x) for x in err["loc"]) or "params"
        raise ApiError(
            422,
            f"params.{where}: {err['msg']}",
            title="Invalid params",
            errors=[{"loc": ["params", *map(str, x["loc"])], "msg": x["msg"]} for x in e.errors()],
        ) from None
    inputs = body.model_dump()["inputs"]
    for role, value in inputs.items():
        if isinstance(value, dict):
            for rel in value:
                _check_relative(f"inputs.{role}", rel)
    shas = [v for v in inputs.values() if isinstance(v, str)]
    shas += [v for d in inputs.values() if isinstance(d, dict) for v in d.values()]
    with db.session() as s:
        missing = [sha for sha in shas if s.get(Asset, sha) is None]
    if missing:
        raise ApiError(404, f"input asset {missing[0]} does not exist; upload it with POST /v1/assets first")
    key = _cache_key(body.kind, inputs, params)
    with db.session() as s:
        done = s.scalars(
            select(JobRow).where(JobRow.cache_key == key, JobRow.status == "succeeded").order_by(JobRow.finished_at)
        ).first()
        if done is not None:
            response.status_code = 200
            return to_model(done, cached=True)
    row = JobRow(
        id=str(uuid.uuid4()),
        kind=body.kind,
        status="queued",
        inputs=inputs,
        params=params,
        cache_key=key,
        idempotency_key=idempotency_key,
        progress=0.0,
        stage="queued",
        attempts=0,
        created_at=utcnow(),
        heartbeat_at=utcnow(),  # when it was sent (see the reaper)
    )
    try:
        with db.session() as s:
            s.add(row)
    except IntegrityError:  # the same Idempotency-Key raced in: answer with the winner
        with db.session() as s:
            first = s.scalars(select(JobRow).where(JobRow.idempotency_key == idempotency_key)).one()
        response.status_code = 200
        return to_model(first)
    if not _send(services, row.id):
        # not sent: take the job back, so a retry of this request (with or without its
        # Idempotency-Key) makes it once; a job a worker already took stays (it was sent)
        with db.session() as s:
            gone = s.execute(
                delete(JobRow).where(JobRow.id == row.id, JobRow.status == "queued", JobRow.attempts == 0)
            ).rowcount  # type: ignore[attr-defined]
        if gone:
            raise ApiError(
                503,
                "the job broker is unreachable, so the job was not recorded; send the same request again "
                f"after {RETRY_AFTER} s",
                headers={"Retry-After": str(RETRY_AFTER)},
            )
    response.headers["Location"] = f"/v1/jobs/{row.id}"
    return to_model(row)


RETRY_AFTER = 5  # seconds, for a 503 when the broker is down


def _send(services: Services, job_id: str) -> bool:
    """Enqueues the job; False (logged, counted) when the broker cannot be reached."""
    try:
        services.enqueue(job_id)
        return True
    except Exception as e:
        services.metrics.enqueue_failures.inc()
        log.warning("job %s: not sent to the broker (%s: %s)", job_id, type(e).__name__, e)
        return False


def _check_relative(where: str, rel: str) -> None:
    """A key of inputs.files: a relative path that a work folder can hold."""
    parts = rel.replace("\\", "/").split("/")
    bad = None
    if not rel or rel.startswith("/") or any(p in ("", ".", "..") for p in parts):
        bad = "must be a relative path inside the folder (no empty, '.' or '..' parts)"
    elif any(ord(c) < 32 for c in rel):
        bad = "has a control character"
    elif len(rel.encode()) > 1024 or any(len(p.encode()) > 255 for p in parts):
        bad = "is too long (each part at most 255 bytes, the whole at most 1024)"
    if bad:
        raise ApiError(422, f"{where} key {rel[:80]!r}{'...' if len(rel) > 80 else ''} {bad}")


def _job_id(job_id: str) -> str:
    """A job id this API could have made (a UUID, 36 characters): anything else is no job,
    without asking a database that may not even store it (PostgreSQL: no NUL in text)."""
    if len(job_id) > 36 or any(ord(c) < 32 for c in job_id):
        raise ApiError(404, f"no job {job_id[:40]!r}; job ids are the UUIDs POST /v1/jobs returns")
    return job_id


def _get(db: Database, job_id: str) -> JobRow:
    with db.session() as s:
        row: JobRow | None = s.get(JobRow, _job_id(job_id))
    if row is None:
        raise ApiError(404, f"no job {job_id}")
    return row


@router.get(
    "/{job_id}",
    operation_id="get_job",
    response_model=Job,
    dependencies=[Depends(require("read"))],
    responses={404: {"description": "Unknown job"}},
)
def get_job(db: DbDep, job_id: str) -> Job:
    return to_model(_get(db, job_id))


@router.get("", operation_id="list_jobs", response_model=JobList, dependencies=[Depends(require("read"))])
def list_jobs(
    db: DbDep,
    status: Annotated[JobStatus | None, Query()] = None,
    kind: Annotated[str | None, Query(pattern="^(omm|dmm-compress|validate)$")] = None,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    cursor: Annotated[str | None, Query(description="next_cursor of the previous page")] = None,
) -> JobList:
    """Newest first."""
    with db.session() as s:
        q = select(JobRow)
        count = select(func.count()).select_from(JobRow)
        if status:
            q, count = q.where(JobRow.status == status), count.where(JobRow.status == status)
        if kind:
            q, count = q.where(JobRow.kind == kind), count.where(JobRow.kind == kind)
        if cursor:
            try:
                created, jid = base64.urlsafe_b64decode(cursor.encode()).decode().split("|", 1)
                at = datetime.fromisoformat(created)
                _job_id(jid)
            except (ValueError, UnicodeDecodeError, ApiError):
                raise ApiError(422, "cursor is not a next_cursor this API returned") from None
            q = q.where((JobRow.created_at < at) | ((JobRow.created_at == at) & (JobRow.id < jid)))
        rows = s.scalars(q.order_by(JobRow.created_at.desc(), JobRow.id.desc()).limit(limit + 1)).all()
        total = s.scalar(count) or 0
    nxt = None
    if len(rows) > limit:
        last = rows[limit - 1]
        nxt = base64.urlsafe_b64encode(f"{last.created_at.isoformat()}|{last.id}".encode()).decode()
        rows = rows[:limit]
    return JobList(items=[to_model(r) for r in rows], next_cursor=nxt, total=total)


@router.post(
    "/{job_id}/cancel",
    operation_id="cancel_job",
    response_model=Job,
    dependencies=[Depends(require("write"))],
    responses={404: {"description": "Unknown job"}, 409: {"description": "Already finished"}},
)
def cancel_job(db: DbDep, job_id: str) -> Job:
    with db.session() as s:
        row: JobRow | None = s.get(JobRow, _job_id(job_id))
        if row is None:
            raise ApiError(404, f"no job {job_id}")
        if row.status in ("succeeded", "failed"):
            raise ApiError(409, f"job {job_id} already {row.status}; nothing to cancel")
        if row.status != "canceled":
            row.status, row.stage, row.finished_at = "canceled", "canceled", utcnow()
    return to_model(_get(db, job_id))


@router.post(
    "/{job_id}/retry",
    operation_id="retry_job",
    status_code=202,
    response_model=Job,
    dependencies=[Depends(require("write"))],
    responses={404: {"description": "Unknown job"}, 409: {"description": "Not failed"}},
)
def retry_job(services: ServicesDep, job_id: str) -> Job:
    with services.db.session() as s:
        row: JobRow | None = s.get(JobRow, _job_id(job_id))
        if row is None:
            raise ApiError(404, f"no job {job_id}")
        if row.status not in ("failed", "canceled"):
            raise ApiError(409, f"job {job_id} is {row.status}; only failed or canceled jobs are retried")
        row.status, row.stage, row.progress, row.error = "queued", "queued for retry", 0.0, None
        row.finished_at, row.worker, row.attempts, row.heartbeat_at = None, None, 0, utcnow()
    if not _send(services, job_id):  # queued: the reaper sends it once the broker answers
        raise ApiError(
            503,
            f"the job broker is unreachable; job {job_id} is queued again and will be sent when the broker "
            "answers (retrying this request is not needed)",
            headers={"Retry-After": str(RETRY_AFTER)},
        )
    return to_model(_get(services.db, job_id))
