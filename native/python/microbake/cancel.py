"""Stopping a running bake from another thread.

>>> token = CancelToken()
>>> # another thread: token.cancel()
>>> dispc1.compress_mesh(..., cancel=token)   # raises microbake.errors.Canceled soon after

The native loops read the token's flag between units of work (one triangle's encode or bake
per thread), so a canceled call returns within milliseconds and frees its threads.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from microbake.errors import Canceled

__all__ = ["CancelToken", "Canceled"]


class CancelToken:
    """A flag a running call polls; :meth:`cancel` sets it (from any thread), for good."""

    def __init__(self) -> None:
        self._flag: npt.NDArray[np.uint32] = np.zeros(1, np.uint32)  # read by the native loops

    def cancel(self) -> None:
        self._flag[0] = 1

    @property
    def canceled(self) -> bool:
        return bool(self._flag[0])

    def check(self) -> None:
        """Raises :class:`Canceled` if the token was canceled (for Python loops)."""
        if self._flag[0]:
            raise Canceled("canceled")
