"""The wire contract of Microbake: models (:mod:`microbake.api.models`), the Python client
(:mod:`microbake.api.client`) and the ``microbake`` CLI (:mod:`microbake.api.cli`)."""

__all__ = ["cli", "client", "models"]
