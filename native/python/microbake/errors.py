"""The exceptions every part of Microbake raises, under one root.

- :class:`MicrobakeError`: the root; catch it to catch anything Microbake raises on purpose.
- :class:`InputError`: the input cannot be read or baked (a bad file, a bad parameter); the
  same input fails again, so it is never worth a retry.
- :class:`LimitExceeded`: an :class:`InputError` whose input is larger than a limit the
  caller set (``limit`` names the parameter, e.g. ``max_pixels``); a bomb is refused before
  it is decoded or allocated.
- :class:`Canceled`: a :class:`microbake.cancel.CancelToken` stopped the call.

Every one has ``code``: the native reason code when the native core raised it (an
``IntEnum`` of ``microbake._native``: ``OmmBakeStatus``, ``DispC1MeshStatus``,
``BaryWriteStatus``; its name says what went wrong), else None.
"""

from __future__ import annotations

__all__ = ["Canceled", "InputError", "LimitExceeded", "MicrobakeError"]


class MicrobakeError(Exception):
    """Anything Microbake raises on purpose; ``code``: the native reason code, if any."""

    code: int | None = None

    def __init__(self, *args: object, code: int | None = None) -> None:
        super().__init__(*args)
        self.code = code


class InputError(MicrobakeError, ValueError):
    """The input cannot be read or baked; retrying the same input fails the same way."""


class LimitExceeded(InputError):
    """The input is larger than the limit ``limit`` (a parameter name, e.g. ``max_pixels``)
    allows; ``value`` is the limit."""

    def __init__(self, message: str, limit: str, value: int, *, code: int | None = None) -> None:
        super().__init__(message, code=code)
        self.limit, self.value = limit, value


class Canceled(MicrobakeError):
    """The call was stopped through its cancel token."""
