"""Reading a run's records for a table: one value by its fields, the models of a suite, the
runtimes timed, the table's agent count and the failures to note. Shared by every table."""

from __future__ import annotations

import math

from mpbench.profile.settings import TABLE_AGENTS
from mpbench.run.records import Record, RunFile

MISSING = "—"  #: the cell of a value not measured


def find(records: list[Record], model: str, metric: str, **fields) -> Record | None:
    """The last record of `metric` for `model` whose fields match, or None. Records over a
    group of scenes (breakdown) match only when `group` is given."""
    fields.setdefault("group", None)
    for r in reversed(records):
        if (
            r.model == model
            and r.metric == metric
            and all(getattr(r, k) == v for k, v in fields.items())
        ):
            return r
    return None


def pick(records: list[Record], model: str, metric: str, **fields) -> float | None:
    """The value of `find`'s record; None if absent or NaN."""
    r = find(records, model, metric, **fields)
    return None if r is None or math.isnan(r.value) else r.value


def fmt(value: float | None, spec: str) -> str:
    """`value` formatted by `spec`, MISSING for None."""
    return MISSING if value is None else format(value, spec)


def raw_cell(value: float | None) -> str:
    """`value` at full precision for a CSV cell, "" for None."""
    return "" if value is None else repr(value)


def table_agents(run: RunFile) -> int:
    """The agent count the efficiency table and plots are at (the run's cost settings)."""
    return int(run.header.settings.get("cost", {}).get("table_agents", TABLE_AGENTS))


def models_of(run: RunFile, *kinds: str) -> list[str]:
    """Models with records of the suites `kinds`, in the order recorded."""
    return list(dict.fromkeys(r.model for r in run.records if r.kind in kinds))


def runtime_settings(run: RunFile, metric: str = "latency_p50_ms") -> list[tuple[str, int]]:
    """(runtime, threads) pairs with records of `metric`: the registry's runtimes in its order,
    then any other (a runtime no longer registered), then predict."""
    from mpbench.profile.runtimes import list_runtimes

    keys = {(r.runtime, r.threads) for r in run.records if r.metric == metric and r.runtime}
    order = {name: i for i, name in enumerate(list_runtimes())}
    order["predict"] = len(order) + 1
    return sorted(keys, key=lambda k: (order.get(k[0], len(order) - 1), k[0], k[1]))


def run_errors(
    run: RunFile | None, kinds: tuple[str, ...] = ("accuracy",), prefix: str = "not scored"
) -> list[str]:
    """The run's failures in the suites `kinds`, and those of the checks before every suite
    (`mpbench.run.precheck`: those models are in no suite), as table notes."""
    from mpbench.run.precheck import KIND as CHECKED

    errors = run.errors if run is not None else []
    return [f"{prefix}: {e}" for e in errors if e.kind in (*kinds, CHECKED)]


UNSTABLE_MARK = "~"  #: after a latency cell the suite marked unstable (`latency_unstable` 1)
#: after a cell measured more than once (`latency_attempts` > 1: all its systems together)
REMEASURED_MARK = "°"
#: after a torch.compile cell one of whose frames ran in eager (`latency_fell_back` 1)
FELL_BACK_MARK = "‡"


#: A cell of the agent sweep this many times slower than the same system on a larger scene is
#: out of line: more agents are never less work, so the machine was slow while it ran.
OUT_OF_LINE_RATIO = 1.5


def sweep_outliers(records: list[Record], ratio: float = OUT_OF_LINE_RATIO) -> set[tuple]:
    """The cells of the agent sweep whose p50 exceeds `ratio` x the least p50 of the same
    system (model, runtime, threads, batch, device) at any larger agent count, as (model,
    runtime, threads, batch, n_agents). A slowdown that lasts a whole cell slows all its
    interleaved systems alike, so spread and drift within the cell do not show it."""
    series: dict[tuple, dict[int, float]] = {}
    for r in records:
        if r.kind == "latency" and r.metric == "latency_p50_ms" and r.n_agents is not None:
            key = (r.model, r.runtime, r.threads, r.batch, r.device)
            series.setdefault(key, {})[r.n_agents] = r.value
    out = set()
    for (model, runtime, threads, batch, _), by_n in series.items():
        ns = sorted(by_n)
        for i, n in enumerate(ns[:-1]):
            if by_n[n] > ratio * min(by_n[m] for m in ns[i + 1 :]):
                out.add((model, runtime, threads, batch, n))
    return out


def fell_back(records: list[Record], model: str, **fields) -> bool:
    """Whether the cell of `fields` ran a frame of torch.compile's module in eager."""
    return bool(pick(records, model, "latency_fell_back", **fields))


def latency_cell(
    records: list[Record], model: str, spec: str, outliers: set | None = None, **fields
) -> str:
    """A p50 cell: `latency_p50_ms` formatted by `spec`, with UNSTABLE_MARK where the same
    fields' `latency_unstable` record is 1 or the cell is in `outliers` (`sweep_outliers`),
    REMEASURED_MARK where it was measured more than once, FELL_BACK_MARK where torch.compile
    fell back to eager in it."""
    text = fmt(pick(records, model, "latency_p50_ms", **fields), spec)
    if text == MISSING:
        return text
    unstable = pick(records, model, "latency_unstable", **fields)
    key = (model, *(fields.get(f) for f in ("runtime", "threads", "batch", "n_agents")))
    batchless = (*key[:3], 1, key[4])  # a sweep cell asked for without its batch of one
    off = outliers is not None and (key in outliers or batchless in outliers)
    again = (pick(records, model, "latency_attempts", **fields) or 1) > 1
    marks = (
        (UNSTABLE_MARK, unstable or off),
        (REMEASURED_MARK, again),
        (FELL_BACK_MARK, fell_back(records, model, **fields)),
    )
    return text + "".join(mark for mark, on in marks if on)


def has_mark(cell: str, mark: str) -> bool:
    """Whether a formatted cell carries `mark` (marks follow the number)."""
    return mark in str(cell)


def unstable_notes(run: RunFile, cells) -> list[str]:
    """The footnotes explaining the marks `cells` (strings) carry."""
    cells = [str(c) for c in cells]
    out = [] if not any(has_mark(c, UNSTABLE_MARK) for c in cells) else _unstable_note(run)
    if any(has_mark(c, REMEASURED_MARK) for c in cells):
        out.append(
            f"{REMEASURED_MARK}: re-measured: a system of the cell was unstable, so every system "
            "of the cell (the runtimes timed together) was measured again, together; the "
            "numbers are all of the last attempt, the earlier ones are in run.json "
            "(latency_attempts, details latency.MODEL.remeasured)"
        )
    if any(has_mark(c, FELL_BACK_MARK) for c in cells):
        out.append(
            f"{FELL_BACK_MARK}: torch.compile fell back to eager: a frame of the compiled module "
            "(an untraceable call such as an LSTM, or one past dynamo's recompile limit) ran in "
            "eager, in this call or an earlier one of the same compiled module; not a compiled "
            "time, and no speed-up is quoted for it (run.json: latency_fell_back, "
            "compile_failed_frames, details latency.MODEL.runtimes.torch-compile.dynamo)"
        )
    return out


def _unstable_note(run: RunFile) -> list[str]:
    """The footnote explaining UNSTABLE_MARK."""
    timing = run.details.get("latency", {}).get("machine", {}).get("timing", {})
    from mpbench.profile.timing import FULL

    spread = timing.get("max_spread", FULL.max_spread)
    drift = timing.get("max_drift", FULL.max_drift)
    ratio = timing.get("thread_collapse_ratio", FULL.thread_collapse_ratio)
    tries = 1 + timing.get("remeasure", FULL.remeasure)
    return [
        f"{UNSTABLE_MARK}: unstable, not to be quoted: the spread (IQR / median) of its calls "
        f"stayed above {spread:g} or the drift between rounds (range of round medians / median) "
        f"above {drift:g} over {tries} measurement(s), or with more threads it took {ratio:g} "
        "times its 1-thread p50 or more (threads waiting for cores held by another process), or "
        f"it took {OUT_OF_LINE_RATIO:g} times as long as the same system on a larger scene of "
        "the agent sweep (the machine slowed during that cell), or torch.compile compiled "
        "during its timed calls; run.json has latency_spread, latency_drift, "
        "latency_thread_ratio, latency_recompiles and the load average"
    ]
