"""Which invocation wrote each row of a table: its session's short git sha in a column, and the
session's command in a note, where a table's rows come from more than one `mpbench` call.

Records name their session (`Record.session`, an index into `RunFile.sessions`); records of
files written before sessions were recorded have none and count as session 0. A table whose rows
all come from session 0 shows no column: the header's command and sha (the file's footer) are
the rows' own. CSV always carries the columns, so that its shape does not depend on the run.
"""

from __future__ import annotations

from collections.abc import Sequence

from mpbench.report.layout import Table
from mpbench.run.records import Record, RunFile

HEADER = "git (session)"  #: the column of per-row provenance
CSV_HEADERS = ["session", "git_sha", "command"]
SHORT_SHA = 7


def session_of(record: Record) -> int:
    """The record's session; 0 for records of files older than sessions."""
    return 0 if record.session is None else record.session


def row_sessions(
    records: Sequence[Record], model: str, kinds: Sequence[str], **fields
) -> tuple[int, ...]:
    """The sessions that wrote `model`'s records of the suites `kinds` (whose `fields` match,
    such as runtime="onnxruntime"), in order."""
    return tuple(
        sorted(
            {
                session_of(r)
                for r in records
                if r.model == model
                and r.kind in kinds
                and all(getattr(r, k) == v for k, v in fields.items())
            }
        )
    )


def _session(run: RunFile | None, i: int) -> dict:
    """Session `i` of the file ({} if it has none such, or there is no file)."""
    return run.sessions[i] if run is not None and 0 <= i < len(run.sessions) else {}


def sha_label(run: RunFile, i: int) -> str:
    """Session `i`'s short sha ("-dirty" if its tree was), or why there is none."""
    s = _session(run, i)
    if not s:
        return "not in the file"
    sha = s.get("git_sha")
    if not sha:
        return "no git"
    return sha[:SHORT_SHA] + ("-dirty" if s.get("git_dirty") else "")


def cell(run: RunFile, sessions: Sequence[int]) -> str:
    """One row's provenance cell: 'sha (i)' per session."""
    return ", ".join(f"{sha_label(run, i)} ({i})" for i in sessions)


def note(run: RunFile, i: int) -> str:
    s = _session(run, i)
    if not s:
        return f"session {i}: not among the file's {len(run.sessions)} sessions"
    when = f", {s['started']}" if s.get("started") else ""
    return f"session {i} (git {sha_label(run, i)}{when}): `{s.get('command') or '?'}`"


def provenance(
    run: RunFile, per_row: Sequence[Sequence[int]]
) -> tuple[list[str] | None, list[str]]:
    """(a cell per row, or None when every row is session 0's; notes naming each session's
    command). Rows all of one later session get no column, but a note saying so."""
    used = sorted({i for row in per_row for i in row})
    if len(used) > 1:
        return [cell(run, row) for row in per_row], [note(run, i) for i in used]
    if used and used[0] != 0:
        return None, [f"every row from {note(run, used[0])}"]
    return None, []


def csv_cells(run: RunFile | None, sessions: Sequence[int]) -> list[str]:
    """The CSV_HEADERS cells of one row: sessions, full shas, commands (';'-joined)."""
    found = [_session(run, i) for i in sessions]
    return [
        ";".join(str(i) for i in sessions),
        ";".join(s.get("git_sha") or "" for s in found),
        ";".join(s.get("command") or "" for s in found),
    ]


def attach(table: Table, run: RunFile, per_row: Sequence[Sequence[int]]) -> Table:
    """Give `table` (one `per_row` entry per measured row) its provenance: the CSV columns
    always, the display column and the notes where rows come from several sessions."""
    table.raw = [list(r) for r in (table.raw if table.raw is not None else table.rows)]
    table.csv_headers = [*(table.csv_headers or table.headers), *CSV_HEADERS]
    for raw, s in zip(table.raw, per_row, strict=True):
        raw += csv_cells(run, s)
    cells, notes = provenance(run, per_row)
    if cells is not None:
        table.align = [*table.aligns(), "left"]
        table.headers = [*table.headers, HEADER]
        table.rows = [[*r, c] for r, c in zip(table.rows, cells, strict=True)]
        table.reported = [[*r, *[""] * (len(table.headers) - len(r))] for r in table.reported]
    table.notes = [*table.notes, *notes]
    return table
