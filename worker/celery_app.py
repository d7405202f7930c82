"""The Celery application of a worker: the broker configuration the API uses too
(:func:`microbake.service.queue.make_celery`) plus the one task, ``microbake.run_job``, with
retries and exponential backoff for transient faults only.
"""

from __future__ import annotations

from typing import Any

from celery import Celery

from microbake.api.contract import TASK_NAME
from microbake.service.config import Settings, load_settings
from microbake.service.db import Database
from microbake.service.queue import make_celery as make_broker_app
from microbake.service.store import BlobStore, make_store

__all__ = ["TASK_NAME", "make_celery"]


def make_celery(settings: Settings) -> Celery:
    app = make_broker_app(settings)
    resources: list[tuple[Database, BlobStore]] = []  # made on the first job, then kept

    @app.task(name=TASK_NAME, bind=True, max_retries=5)  # type: ignore[untyped-decorator]
    def run_job_task(self: Any, job_id: str) -> str:
        from microbake.worker.runner import TransientError, give_up, run_job

        if not resources:
            resources.append((Database(settings.database_url), make_store(settings)))
        db, store = resources[0]
        try:
            return run_job(job_id, settings, db, store)
        except TransientError as e:
            if self.request.retries >= self.max_retries:  # bounded: the job fails, it does not wait forever
                give_up(db, job_id, str(e)[:500])
                return "gave up"
            raise self.retry(exc=e, countdown=min(60, 2**self.request.retries)) from e

    return app


def default_app() -> Celery:
    """For ``celery -A microbake.worker.celery_app:default_app``: settings from the environment."""
    return make_celery(load_settings())
