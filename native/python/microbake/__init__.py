"""Microbake: bakes ray-tracing micromaps (opacity and displacement) into ``.bary`` files.

Public modules:

- :mod:`microbake.grid`: the micromesh grid, u-major and bird-curve orders.
- :mod:`microbake.bary`: read, build and validate ``.bary`` files.
- :mod:`microbake.api`: the wire contract and the ``microbake`` command line.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("microbake")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without metadata
    __version__ = "0.0.0"

__all__ = ["__version__"]
