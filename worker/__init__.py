"""Celery workers: thin tasks over the plain pipeline functions (load -> bake -> write).

- :mod:`microbake.worker.pipeline`: the job kinds as plain functions (no Celery, no DB).
- :mod:`microbake.worker.runner`: one job's run against the DB and store, idempotent; the
  reaper that re-queues jobs whose worker went silent.
- :mod:`microbake.worker.celery_app`: the Celery app and its one task.
"""

__all__ = ["celery_app", "pipeline", "runner"]
