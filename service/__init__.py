"""The baking service (FastAPI): routes, content-addressed store, metadata DB.

- :mod:`microbake.service.app`: ``create_app(settings)``.
- :mod:`microbake.service.config`: settings from the environment / a TOML file.
- :mod:`microbake.service.db`: SQLAlchemy models, Alembic migrations.
- :mod:`microbake.service.store`: content-addressed blobs (filesystem, S3).
- :mod:`microbake.service.gc`: garbage collection of unreferenced blobs.
"""

__all__ = ["app", "config", "db", "gc", "store"]
