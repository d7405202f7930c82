"""Celery workers: thin tasks over the plain pipeline functions (load -> bake -> write).

- :mod:`microbake.worker.pipeline`: the job kinds as plain functions (no Celery, no DB).
- :mod:`microbake.worker.runner`: one job's run against the DB and store, idempotent.
- :mod:`microbake.worker.celery_app`: the Celery app and its one task.

The worker uses the service's persistence layer (``microbake.service.config``, ``db``,
``store``, ``queue``); the service never imports the worker: it sends the task by name.
"""

__all__ = ["celery_app", "pipeline", "runner"]
