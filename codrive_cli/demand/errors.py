"""Demand input errors: the CLI maps RequestFileError (and so these) to exit code 2, before any work."""

from __future__ import annotations



class RequestFileError(ValueError):
    """Requests that cannot be built: an unreadable table, or a generator that cannot place a request."""


class TripTableError(RequestFileError):
    """A trip table (or zone table) that cannot be read at all, or has no usable columns."""

    def __init__(self, path, reason: str):
        self.path, self.reason = str(path), reason
        super().__init__(f"trip table {path}: {reason}")


__all__ = ["RequestFileError", "TripTableError"]
