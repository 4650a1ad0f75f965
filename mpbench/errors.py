"""Errors meant for the user: one line naming the file or argument and the reason."""

from __future__ import annotations


class MpbenchError(Exception):
    """An error the CLI prints as one line, without a traceback."""


class DataError(MpbenchError):
    """A data file that cannot be used.

    `kind` is a short, stable category ("empty file", "no AGENT track", ...) by which bulk loads
    count the files they skip; `reason` adds the particulars.
    """

    def __init__(self, path: str, kind: str, reason: str | None = None):
        self.path = str(path)
        self.kind = kind
        self.reason = reason or kind
        super().__init__(f"{self.path}: {self.reason}")

    def __reduce__(self):  # survive pickling back from worker processes
        return (DataError, (self.path, self.kind, self.reason))
