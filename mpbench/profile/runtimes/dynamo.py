"""What torch.compile did, from dynamo's own counters (`torch._dynamo.utils.counters`), and its
log lines kept instead of printed.

`DynamoCounts.now()` reads the counters (process-wide and cumulative), `after.since(before)`
the part of them one stretch of calls caused: graphs compiled (`stats.unique_graphs`), graph
breaks (`graph_break`, a graph split where dynamo runs a call it cannot trace in Python), frames
dynamo gave up on (`frames.total - frames.ok`: that frame, or the rest of it, runs in eager -
an untraceable call such as an LSTM, or a recompile limit hit), and, of those, recompile-limit
hits (`unimplemented` "Dynamo recompile limit exceeded"). A frame that hit the limit runs its
existing graphs only from then on (dynamo's RUN_ONLY): a later new shape runs in eager with no
counter moving, which is why a compiled module's first fallback is kept for good
(`torch_runtimes.CompiledEngine`).

`quiet_logs()` collects the WARNING records of torch's loggers (dynamo's recompile and
graph-break warnings print some 30 lines a model) into a list for the run's details, and every
warning in full, Python `warnings` too, into another for the run's `compile.log`
(`mpbench.run.cost.compile_log`).
"""

from __future__ import annotations

import contextlib
import logging
import warnings
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field

#: The `unimplemented` reason dynamo gives for a frame over its recompile limit.
LIMIT_REASON = "Dynamo recompile limit exceeded"
#: Reasons (the first line of each) and log lines kept, at most.
MAX_REASONS, MAX_LOGS = 8, 40
#: Characters kept of one log line or reason.
LINE_CHARS = 300


def _reason(key: str) -> str:
    """A counter's reason in one line: its first line (dynamo's kind of graph break) and its
    explanation, where it gives one."""
    lines = [ln.strip() for ln in key.strip().splitlines() if ln.strip()]
    if not lines:
        return ""
    why = next((ln for ln in lines[1:] if ln.startswith("Explanation:")), "")
    text = f"{lines[0]}: {why.removeprefix('Explanation:').strip()}" if why else lines[0]
    return text[:LINE_CHARS]


@dataclass(frozen=True)
class DynamoCounts:
    """Dynamo's counters that say whether compiled code ran (module docstring)."""

    frames: int = 0  #: frames dynamo was asked to convert
    frames_ok: int = 0  #: of those, converted
    graphs: int = 0  #: graphs compiled
    graph_breaks: int = 0
    limit_hits: int = 0  #: frames over `recompile_limit` or `accumulated_recompile_limit`
    #: why: graph-break and unimplemented reasons -> count (first lines)
    reasons: dict[str, int] = field(default_factory=dict)

    @property
    def failed_frames(self) -> int:
        """Frames dynamo gave up on: they (or their rest) ran in eager."""
        return self.frames - self.frames_ok

    @classmethod
    def now(cls) -> DynamoCounts:
        """The counters as they are (process-wide, since dynamo was loaded or reset)."""
        from torch._dynamo.utils import counters

        reasons: dict[str, int] = {}
        for group in ("graph_break", "unimplemented"):
            for key, n in counters[group].items():
                line = _reason(key)
                reasons[line] = reasons.get(line, 0) + n
        limit = sum(n for k, n in counters["unimplemented"].items() if k.startswith(LIMIT_REASON))
        return cls(
            frames=counters["frames"]["total"],
            frames_ok=counters["frames"]["ok"],
            graphs=counters["stats"]["unique_graphs"],
            graph_breaks=sum(counters["graph_break"].values()),
            limit_hits=limit,
            reasons=reasons,
        )

    def since(self, before: DynamoCounts) -> DynamoCounts:
        """What happened between `before` and these counts."""
        grown = {k: n - before.reasons.get(k, 0) for k, n in self.reasons.items()}
        return DynamoCounts(
            frames=self.frames - before.frames,
            frames_ok=self.frames_ok - before.frames_ok,
            graphs=self.graphs - before.graphs,
            graph_breaks=self.graph_breaks - before.graph_breaks,
            limit_hits=self.limit_hits - before.limit_hits,
            reasons={k: n for k, n in grown.items() if n > 0},
        )

    def plus(self, other: DynamoCounts) -> DynamoCounts:
        """Both stretches together."""
        reasons = dict(self.reasons)
        for k, n in other.reasons.items():
            reasons[k] = reasons.get(k, 0) + n
        return DynamoCounts(
            self.frames + other.frames,
            self.frames_ok + other.frames_ok,
            self.graphs + other.graphs,
            self.graph_breaks + other.graph_breaks,
            self.limit_hits + other.limit_hits,
            reasons,
        )

    def to_json(self) -> dict:
        """As details: the counts, `failed_frames`, and the most frequent reasons."""
        d = asdict(self)
        top = sorted(self.reasons.items(), key=lambda kv: -kv[1])[:MAX_REASONS]
        d["reasons"] = dict(top)
        return {**d, "failed_frames": self.failed_frames}


class _Collect(logging.Filter):
    """A handler filter that keeps WARNING records' text (lines, at most MAX_LOGS, in `out`;
    each record whole, named by its logger, in `every`) and lets none through."""

    def __init__(self, out: list[str], every: list[str]):
        super().__init__()
        self.out, self.every = out, every
        self.seen: dict[int, logging.LogRecord] = {}  #: held, so that no id is reused

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING or id(record) in self.seen:
            return False  # a record may reach several handlers: each is kept once
        self.seen[id(record)] = record
        self.every.append(f"{record.name}: {record.getMessage()}")
        for line in record.getMessage().splitlines():
            if line.strip() and len(self.out) < MAX_LOGS:
                self.out.append(line.strip()[:LINE_CHARS])
        return False


def _torch_handlers() -> list[logging.Handler]:
    """The handlers torch installs on its own loggers (which do not propagate)."""
    loggers = [logging.getLogger("torch")] + [
        logging.getLogger(name)
        for name in list(logging.root.manager.loggerDict)
        if name.startswith("torch.")
    ]
    return list({id(h): h for lg in loggers for h in lg.handlers}.values())


@contextlib.contextmanager
def quiet_logs(every: list[str] | None = None) -> Iterator[list[str]]:
    """Within it, torch's log records and Python warnings are not printed; the lines of
    torch's warnings are collected into the list yielded (at most MAX_LOGS), and each warning
    whole into `every` where given."""
    lines: list[str] = []
    every = [] if every is None else every
    collect = _Collect(lines, every)
    handlers = _torch_handlers()
    for h in handlers:
        h.addFilter(collect)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            yield lines
    finally:
        for h in handlers:
            h.removeFilter(collect)
        every += [f"{w.category.__name__}: {w.message}" for w in caught]


@dataclass
class Watched:
    """What one stretch of compiled calls did: `counts` (filled on leaving `watch`) and the
    warning lines torch logged."""

    counts: DynamoCounts = field(default_factory=DynamoCounts)
    logs: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  #: every warning, whole (`quiet_logs`)


@contextlib.contextmanager
def watch() -> Iterator[Watched]:
    """The counters' change over the block, and its torch warnings, kept not printed."""
    seen = Watched()
    before = DynamoCounts.now()
    with quiet_logs(seen.warnings) as lines:
        try:
            yield seen
        finally:
            seen.counts = DynamoCounts.now().since(before)
            seen.logs = lines
