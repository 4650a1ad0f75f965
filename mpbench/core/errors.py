"""Errors meant for the user: one line naming the file or argument and the reason."""

from __future__ import annotations

import re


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


def first_line(e: BaseException) -> str:
    """The root cause of `e` in one line: its type and first line of text (joined with the next
    where that one ends in ':'), without colour codes, at most 300 characters."""
    chain = [e]
    while (nxt := chain[-1].__cause__ or chain[-1].__context__) is not None and nxt not in chain:
        chain.append(nxt)
    e = chain[-1]
    lines = [ln.strip() for ln in re.sub(r"\x1b\[[0-9;]*m", "", str(e)).splitlines() if ln.strip()]
    text = " ".join(lines[:2]) if len(lines) > 1 and lines[0].endswith(":") else "".join(lines[:1])
    return (f"{type(e).__name__}: {text}" if text else type(e).__name__)[:300]
