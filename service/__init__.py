"""The baking service (FastAPI): routes, content-addressed store, metadata DB, dashboard.

Arrives with issue 5; this package only reserves the import name ``microbake.service``.
"""

__all__: list[str] = []
