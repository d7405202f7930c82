"""The exceptions every part of Microbake raises, under one root.

- :class:`MicrobakeError`: the root; catch it to catch anything Microbake raises on purpose.
- :class:`InputError`: the input cannot be read or baked (a bad file, a bad parameter); the
  same input fails again, so it is never worth a retry.
- :class:`Canceled`: a :class:`microbake.cancel.CancelToken` stopped the call.
"""

from __future__ import annotations

__all__ = ["Canceled", "InputError", "MicrobakeError"]


class MicrobakeError(Exception):
    """Anything Microbake raises on purpose."""


class InputError(MicrobakeError, ValueError):
    """The input cannot be read or baked; retrying the same input fails the same way."""


class Canceled(MicrobakeError):
    """The call was stopped through its cancel token."""
