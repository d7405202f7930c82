"""Celery workers: thin tasks over the plain pipeline functions (load -> bake -> write).

Arrives with issue 5; this package only reserves the import name ``microbake.worker``.
"""

__all__: list[str] = []
