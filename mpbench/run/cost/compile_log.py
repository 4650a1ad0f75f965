"""torch.compile's warnings, kept out of the run's output: `OUT/compile.log` beside `run.json`.

Dynamo and inductor warn as they compile (graph breaks, recompiles, the recompile limit: some 30
lines for a model with an LSTM). The runtime collects them instead of letting them print
(`runtimes.dynamo.quiet_logs`); after a model is timed, `log_warnings` appends them to
`compile.log` as one block headed by the model, runtime and time, in a single append-mode write
flushed to disk, so a run killed midway leaves every finished block readable. The run records
their number per model and runtime (`compile_warnings`, kind "latency"), and stderr gets one line
per model that warned: "torch.compile: N warnings for MODEL, see OUT/compile.log".
"""

from __future__ import annotations

import os
from datetime import UTC, datetime
from pathlib import Path

from mpbench.core.log import say
from mpbench.run.records import Record

LOG_FILE = "compile.log"
METRIC = "compile_warnings"
#: Indent of a warning's later lines in the log, under its first.
INDENT = "    "


def _block(model: str, runtime: str, warnings: list[str]) -> str:
    """A model's warnings as one block of the log: a header, then each warning, its later
    lines indented."""
    when = datetime.now(UTC).isoformat(timespec="seconds")
    out = [f"== {model}, {runtime}, {when}: {len(warnings)} warnings =="]
    for w in warnings:
        first, *rest = w.splitlines() or [""]
        out += [first, *(INDENT + line for line in rest)]
    return "\n".join(out) + "\n\n"


def append_log(path: Path, text: str) -> None:
    """Append `text` to `path` in one write on an append-mode descriptor, synced to disk."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, text.encode())
        os.fsync(fd)
    finally:
        os.close(fd)


def log_warnings(folder: Path, model: str, engines: dict) -> list[Record]:
    """For each compiling engine of `model` (one with an `account()`), its warnings appended to
    `folder/compile.log` and a `compile_warnings` record of their number (0 included); one line
    on stderr per runtime that warned."""
    out = []
    for runtime, engine in engines.items():
        if not engine.account():
            continue
        warnings = engine.warnings()
        if warnings:
            log = Path(folder) / LOG_FILE
            append_log(log, _block(model, runtime, warnings))
            say(f"{runtime.replace('torch-compile', 'torch.compile')}: {len(warnings)} warnings "
                f"for {model}, see {log}")  # fmt: skip
        common = dict(k=None, split="", n=1, kind="latency", runtime=runtime)
        out.append(Record(model, METRIC, float(len(warnings)), **common))
    return out
