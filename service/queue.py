"""The broker: one Celery app configuration for the API (which sends) and the workers (which
run the task); the task itself is registered by :mod:`microbake.worker.celery_app`.

``filesystem://`` (the embedded default) keeps messages as files under the data directory,
so no broker server is needed; ``redis://...`` is the deployment. Either way: acks late
and rejected back to the queue when a worker process dies, one message prefetched per
process, a visibility timeout above the hard time limit, soft and hard time limits.

The API enqueues by name (:data:`microbake.api.contract.TASK_NAME`): it never imports the
worker, the pipeline or the native code.
"""

from __future__ import annotations

from typing import Any

from celery import Celery

from microbake.api.contract import TASK_NAME
from microbake.service.config import Settings

__all__ = ["QUEUE", "TASK_NAME", "make_celery"]

QUEUE = "microbake"


def make_celery(settings: Settings) -> Celery:
    """A Celery app for the configured broker, without tasks (the API sends by name)."""
    broker = settings.broker_url
    if settings.embedded_broker:
        from microbake.service.fs_transport import SCHEME, register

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
        task_default_queue=QUEUE,
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        worker_enable_remote_control=not settings.embedded_broker,  # the filesystem transport has no fanout
        broker_heartbeat=0,
    )
    return app
