"""The wire contract of Microbake: models, the Python client and the ``microbake`` CLI."""

__all__: list[str] = []
