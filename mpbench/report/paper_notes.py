"""What every paper-style table says besides its cells: the request it answers (`Ask`), the
short task and data phrases of its caption, the footnotes on failures and empty cells, and its
provenance lines (the `mpbench table` call, the data and content hashes, each session's git
revision and command)."""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

from mpbench.report import sessions
from mpbench.report.lookup import MISSING
from mpbench.report.measured import SYNTHETIC, split_kind, split_text
from mpbench.report.paper_style import matches, split_list
from mpbench.run.records import RunFile, RunHeader

SOURCE_NAMES = {"av1": "Argoverse 1", "av2": "Argoverse 2"}  #: data schemes in captions
NOT_RECORDED = "not recorded"


@dataclass(frozen=True)
class Ask:
    """What `mpbench table --style paper` was asked for."""

    path: Path
    kind: str
    fmt: str = "md"
    reported: bool = False
    models: str | None = None  #: --models, comma-separated patterns
    columns: str | None = None  #: --columns, comma-separated names

    def command(self) -> str:
        """The `mpbench table` call that renders this table again."""
        words = ["mpbench", "table", str(self.path), "--kind", self.kind, "--style", "paper"]
        words += [w for o, v in (("--models", self.models), ("--columns", self.columns)) if v
                  for w in (o, v)]  # fmt: skip
        words += ["--format", self.fmt] + (["--reported"] if self.reported else [])
        return shlex.join(words)


def task_text(header: RunHeader) -> str:
    """ "AV1 task (2 s observed, 3 s predicted)"."""
    label, _, seconds = header.task_obj().caption().partition(": ")
    return f"{label} ({seconds})"


def data_text(header: RunHeader) -> str:
    """Where the scores are from, short: the source by name and the split."""
    scheme, _, arg = header.data.partition(":")
    where = split_text(header.split, split_kind(header))
    if scheme == SYNTHETIC:
        return where
    name = SOURCE_NAMES.get(scheme, scheme)
    return f"{name} ({Path(arg).name or arg}), {where}" if arg else f"{name}, {where}"


def qualnames(run: RunFile) -> dict[str, str]:
    """Model -> its `package.name`, which --models patterns may match too."""
    return {m: str(d.get("qualname") or "") for m, d in run.models.items()}


def failed_models(run: RunFile, kinds: tuple[str, ...]) -> list[str]:
    """The models that failed in the suites `kinds`."""
    return list(dict.fromkeys(e.model for e in run.errors if e.kind in kinds))


def failure_notes(run: RunFile, ask: Ask, kinds: tuple[str, ...]) -> list[str]:
    """The failures in the suites `kinds` of the models --models asks for (all if not given),
    with or without a row."""
    patterns = split_list(ask.models) if ask.models is not None else ["*"]
    names = qualnames(run)
    return [
        f"not measured: {e}"
        for e in run.errors
        if e.kind in kinds and any(matches(e.model, p, names) for p in patterns)
    ]


def missing_notes(
    missing: dict[str, list[str]], reasons: dict[str, str] | None = None
) -> list[str]:
    """Footnotes for empty cells no other note explains (model -> the columns it lacks): one
    per set of columns and reason (`reasons`: model -> what the run recorded about it)."""
    groups: dict[tuple, list[str]] = {}
    for m, cols in missing.items():
        if cols:
            groups.setdefault((tuple(cols), (reasons or {}).get(m, "")), []).append(m)
    return [
        f"{MISSING} : {', '.join(cols)} not measured for {', '.join(ms)}"
        + (f" ({why})" if why else "")
        for (cols, why), ms in groups.items()
    ]


def _session(run: RunFile, i: int) -> dict:
    """Session `i` of the file; for a file older than sessions, the header's invocation."""
    if not run.sessions:
        h = run.header
        return {"git_sha": h.git_sha, "git_dirty": h.git_dirty, "started": h.created,
                "command": h.command}  # fmt: skip
    return run.sessions[i] if 0 <= i < len(run.sessions) else {}


def provenance(run: RunFile, ask: Ask, models: list[str], kinds: tuple[str, ...]) -> list[str]:
    """The comment lines above a paper table: how to render it again, the data and its content
    hashes, and the git revision and command of each session that wrote the records of `kinds`
    of the shown rows (`models`), with the rows of each where there are several."""
    h = run.header
    lines = [
        f"mpbench {h.mpbench_version}, paper style; rendered by: {ask.command()}",
        f"data: {h.data}, split {h.split} ({split_kind(h)}), {h.n_scenes} scenes, "
        f"content hash {h.content_hash}; maps {h.map}",
    ]
    if h.train_content_hash:
        lines.append(
            f"fitted on: {h.train_data or h.data}, split {h.train_split}, "
            f"content hash {h.train_content_hash}"
        )
    by_row = {m: sessions.row_sessions(run.records, m, kinds) for m in models}
    used = sorted({i for s in by_row.values() for i in s})
    for i in used:
        s = _session(run, i)
        tree = " (dirty tree)" if s.get("git_dirty") else ""
        lines.append(
            f"session {i}: git {s.get('git_sha') or NOT_RECORDED}{tree}, "
            f"{s.get('started') or NOT_RECORDED}: {s.get('command') or NOT_RECORDED}"
        )
        if len(used) > 1:
            lines.append(f"session {i} wrote: {', '.join(m for m, s in by_row.items() if i in s)}")
    return lines
