"""The Celery application: one task, ``microbake.run_job``, on the configured broker.

``filesystem://`` (the embedded default) keeps messages as files under the data directory,
so no broker server is needed; ``redis://...`` is the deployment. Either way: acks late
and rejected back to the queue when a worker process dies, one message prefetched per
process, a visibility timeout above the hard time limit, soft and hard time limits, and
retries with exponential backoff for transient faults only.
"""

from __future__ import annotations

import functools
from typing import Any

from celery import Celery

from microbake.service.config import Settings, load_settings

__all__ = ["TASK_NAME", "make_celery"]

TASK_NAME = "microbake.run_job"


def make_celery(settings: Settings) -> Celery:
    broker = settings.broker_url
    if settings.embedded_broker:
        from microbake.worker.fs_transport import SCHEME, register

        register()  # kombu's filesystem transport, with atomic message files
        broker = f"{SCHEME}://"
    app = Celery("microbake", broker=broker, set_as_current=False)
    transport: dict[str, Any] = {"visibility_timeout": settings.job_time_limit + 600}
    if settings.embedded_broker:
        folder = settings.broker_folder()
        (folder / "queue").mkdir(parents=True, exist_ok=True)
        (folder / "processed").mkdir(parents=True, exist_ok=True)
        (folder / "control").mkdir(parents=True, exist_ok=True)
        transport.update(
            data_folder_in=str(folder / "queue"),
            data_folder_out=str(folder / "queue"),
            processed_folder=str(folder / "processed"),
            control_folder=str(folder / "control"),  # else kombu makes ./control in the working directory
            store_processed=False,
            polling_interval=0.02,  # the transport polls the folder (default 1 s: a second per job)
        )
    app.conf.update(
        broker_transport_options=transport,
        broker_connection_retry_on_startup=True,
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_time_limit=settings.job_time_limit,
        task_soft_time_limit=settings.job_soft_time_limit,
        task_ignore_result=True,
        task_default_queue="microbake",
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        worker_enable_remote_control=not settings.embedded_broker,  # the filesystem transport has no fanout
        broker_heartbeat=0,
    )

    @app.task(name=TASK_NAME, bind=True, max_retries=5)  # type: ignore[untyped-decorator]
    def run_job_task(self: Any, job_id: str) -> str:
        from microbake.worker.runner import TransientError, give_up, run_job

        db, store = _resources(settings)
        try:
            return run_job(job_id, settings, db, store)
        except TransientError as e:
            if self.request.retries >= self.max_retries:  # bounded: the job fails, it does not wait forever
                give_up(db, job_id, str(e)[:500])
                return "gave up"
            raise self.retry(exc=e, countdown=min(60, 2**self.request.retries)) from e

    return app


@functools.lru_cache(maxsize=4)
def _resources(settings: Settings) -> tuple[Any, Any]:
    from microbake.service.db import Database
    from microbake.service.store import make_store

    return Database(settings.database_url), make_store(settings)


def default_app() -> Celery:
    """For ``celery -A microbake.worker.celery_app:default_app``: settings from the environment."""
    return make_celery(load_settings())
