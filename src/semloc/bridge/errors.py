"""The bridge layer's error types (see :mod:`semloc.errors`); no Zenoh import."""
from __future__ import annotations

from semloc.errors import SemlocError

__all__ = ["BridgeError", "SessionError"]


class BridgeError(SemlocError):
    """The bridge layer's error type: a Zenoh session, configuration or wire message."""


class SessionError(BridgeError, ValueError):
    """A Zenoh configuration that cannot be used or a session that cannot be opened; names the file or endpoint."""
