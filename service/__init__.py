"""The baking service (FastAPI): routes, content-addressed store, metadata DB.

- :mod:`microbake.service.app`: ``create_app(settings)``.
- :mod:`microbake.service.config`: settings (pydantic-settings) from the environment / a TOML file.
- :mod:`microbake.service.deps`: the routes' typed dependencies.
- :mod:`microbake.service.db`: SQLAlchemy models, Alembic migrations.
- :mod:`microbake.service.store`: content-addressed blobs (filesystem, S3).
- :mod:`microbake.service.queue`: the broker's Celery configuration (the API sends by task name).
- :mod:`microbake.service.reaper`: re-queues jobs whose worker went silent.
- :mod:`microbake.service.gc`: garbage collection of unreferenced blobs.

The worker uses ``config``, ``db``, ``store`` and ``queue``; nothing here imports the worker.
"""

__all__ = ["app", "config", "db", "deps", "gc", "queue", "reaper", "store"]
