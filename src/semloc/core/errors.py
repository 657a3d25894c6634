"""The core layer's error type (see :mod:`semloc.errors`)."""
from __future__ import annotations

from semloc.errors import SemlocError


class CoreError(SemlocError, ValueError):
    """A bad map, event, parameter or probability; the message names it."""


__all__ = ["CoreError"]
