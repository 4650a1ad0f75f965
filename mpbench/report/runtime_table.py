"""The efficiency table's runtime block: per model and runtime, what it costs as deployed.

Per (model, runtime) timed by the latency suite, one scene of N = the run's table agent count,
1 thread: p50 (ms), the speed-up over torch eager (eager p50 / p50), the seconds spent preparing
(export, compile, quantise; for torch-compile also the compiles that later input shapes cost),
whether the runtime is exact, and for a non-exact one the accuracy it costs: `MODEL@RUNTIME`
minus `MODEL` (the accuracy suite's rows), minFDE at the run's largest K up to the model's modes
(K = 6 for models of six modes or more, by default), FDE at K = 1 otherwise, metres (positive:
worse).

A torch-compile cell one of whose frames ran in eager (`latency_fell_back`) is marked and its
speed-up reads "fell back to eager": it is never quoted as compiled. The notes give, per model,
what dynamo did (graphs, graph breaks, frames in eager and why) and the variants that could not
be scored (a module never called, outputs bit-identical to eager).
"""

from __future__ import annotations

from mpbench.core.task import K_VALUES
from mpbench.report import sessions
from mpbench.report.layout import Table
from mpbench.report.lookup import (
    MISSING,
    REMEASURED_MARK,
    UNSTABLE_MARK,
    fell_back,
    fmt,
    latency_cell,
    models_of,
    pick,
    runtime_settings,
    sweep_outliers,
    table_agents,
    unstable_notes,
)
from mpbench.run.records import RunFile

EAGER, PREDICT = "torch-eager", "predict"
#: Formats of p50, speed-up, prepare, recompiles and accuracy change.
SPECS = (".3f", ".2f", ".1f", ".1f", "+.3f")
#: The speed-up cell of a compiled cell that ran a frame in eager.
FELL_BACK = "fell back to eager"
COMPILE = "torch-compile"


def accuracy_metric(run: RunFile, model: str) -> tuple[str, int]:
    """(metric, K) the accuracy change of `model`'s runtimes is given in: minFDE at the largest
    K the run scores it at (`Task.ks_for`: the run's Ks up to its modes, or its own modes
    below the largest), FDE at K = 1 where none above 1 is."""
    from mpbench.eval.registry import name_of_term

    modes = int(run.models.get(model, {}).get("modes") or 1)
    k = max((k for k in run.header.task_obj().ks_for(modes) if k > 1), default=1)
    return name_of_term("fde", k), k


def _accuracy_text(run: RunFile) -> str:
    """The caption's words on the accuracy metric (`accuracy_metric`)."""
    task = run.header.task_obj()
    multi = [k for k in task.ks if k > 1]
    modes = {int(m.get("modes") or 1) for m in run.models.values()}
    between = [m for m in sorted(modes) if 1 < m < task.k_multi and m not in task.ks]
    own = "".join(f", minFDE@{m} for {m}-mode models" for m in between)  # `Task.ks_for`
    if multi == [K_VALUES[-1]]:
        return f"minFDE@{multi[0]} for six-mode models{own}, FDE@1 otherwise"
    if not multi:
        return "FDE@1"
    return (
        f"minFDE at the largest of K = {', '.join(map(str, multi))} up to the model's "
        f"modes{own}, FDE@1 otherwise"
    )


def _exact(run: RunFile, model: str, runtime: str) -> bool | None:
    """Whether `runtime` is exact, as the latency suite recorded it (else the registry)."""
    found = run.details.get("latency", {}).get(model, {})
    entry = (found.get("runtimes") or {}).get(runtime) if isinstance(found, dict) else None
    if isinstance(entry, dict) and "exact" in entry:
        return bool(entry["exact"])
    from mpbench.core.errors import MpbenchError
    from mpbench.profile.runtimes import get_runtime

    try:
        return get_runtime(runtime).exact
    except MpbenchError:
        return None


def runtimes_table(run: RunFile) -> Table:
    """One row per model and runtime timed (module docstring)."""
    from mpbench.run.runtime_accuracy import variant_name

    n = table_agents(run)
    recs = run.records
    lat = dict(threads=1, n_agents=n, batch=1)
    outliers = sweep_outliers(recs)
    runtimes = [r for r, t in runtime_settings(run) if t == 1 and r != PREDICT]
    headers = [
        "Model",
        "Runtime",
        "Exact",
        f"p50 (ms), N={n}",
        "Speed-up over eager",
        "Prepare (s)",
        "Recompiles (s)",
        "Accuracy metric",
        "Accuracy change (m)",
    ]
    rows, raw, origin = [], [], []
    for m in models_of(run, "latency"):
        eager = pick(recs, m, "latency_p50_ms", runtime=EAGER, **lat)
        metric, k = accuracy_metric(run, m)
        base = pick(recs, m, metric, kind="accuracy", k=k)
        for rt in runtimes:
            p50 = pick(recs, m, "latency_p50_ms", runtime=rt, **lat)
            if p50 is None:
                continue
            exact = _exact(run, m, rt)
            variant = pick(recs, variant_name(m, rt), metric, kind="accuracy", k=k)
            change = None if exact or variant is None or base is None else variant - base
            eager_ran = fell_back(recs, m, runtime=rt, **lat)
            speedup = None if eager is None or p50 <= 0 or eager_ran else eager / p50
            values = [
                p50,
                speedup,
                pick(recs, m, "prepare_s", runtime=rt),
                pick(recs, m, "recompile_s", runtime=rt),
                change,
            ]
            label = {True: "yes", False: "no", None: MISSING}[exact]
            shown = f"{metric}@{k}" if exact is False else MISSING
            cells = [fmt(v, s) for v, s in zip(values, SPECS, strict=True)]
            cells[0] = latency_cell(recs, m, SPECS[0], outliers, runtime=rt, **lat)
            if speedup is not None:
                cells[1] += _speed_marks(recs, m, rt, outliers, lat)
            cells[1] = FELL_BACK if eager_ran else cells[1]
            full = ["" if v is None else repr(v) for v in values]
            full[1] = FELL_BACK if eager_ran else full[1]
            rows.append([m, rt, label, *cells[:4], shown, cells[4]])
            raw.append([m, rt, label, *full[:4], shown, full[4]])
            origin.append(sessions.row_sessions(recs, m, ("latency",), runtime=rt))
    caption = (
        f"Runtimes: the module of each model on each runtime, one scene of {n} agents, 1 "
        "thread. Speed-up = torch eager p50 / p50. Prepare: export, compile or quantise "
        "seconds, apart from latency; Recompiles: torch.compile's compiles of later input "
        "shapes (other agent counts, batches); a torch.compile row one of whose frames ran in "
        f"eager reads '{FELL_BACK}' instead of a speed-up. Exact runtimes match torch eager "
        "within the parity tolerance; for the others, the accuracy change is MODEL@RUNTIME "
        f"minus MODEL on the accuracy split ({_accuracy_text(run)}; metres, positive = worse)."
    )
    align = ["left"] * 3 + ["right"] * 4 + ["left", "right"]
    notes = unstable_notes(run, [c for r in rows for c in r]) + compile_notes(run)
    notes += variant_errors(run) + _static_notes(run)
    table = Table(caption, headers, rows, align=align, raw=raw, notes=notes)
    return sessions.attach(table, run, origin)


def _speed_marks(recs, m: str, rt: str, outliers: set, lat: dict) -> str:
    """The marks of a speed-up: UNSTABLE_MARK if its cell or eager's is unstable or out of
    line, REMEASURED_MARK if the cell (both, measured together) was measured again."""
    n = lat["n_agents"]
    unstable = any(
        pick(recs, m, "latency_unstable", runtime=r, **lat) or (m, r, 1, 1, n) in outliers
        for r in (rt, EAGER)
    )
    again = (pick(recs, m, "latency_attempts", runtime=rt, **lat) or 1) > 1
    return (UNSTABLE_MARK if unstable else "") + (REMEASURED_MARK if again else "")


def _static_notes(run: RunFile) -> list[str]:
    """The ONNX graphs that had static shapes (`cost_tables.static_notes`)."""
    from mpbench.report.cost_tables import static_notes

    return static_notes(run)


def compile_notes(run: RunFile) -> list[str]:
    """Per model and thread count timed on torch-compile, what dynamo did over its calls:
    graphs, graph breaks, frames in eager (and limit hits), and the most frequent reasons."""
    out = []
    for m in models_of(run, "latency"):
        found = run.details.get("latency", {}).get(m, {})
        entry = (
            ((found.get("runtimes") or {}).get(COMPILE) or {}) if isinstance(found, dict) else {}
        )
        for threads, region in (entry.get("dynamo") or {}).get("regions", {}).items():
            c = region.get("counts", {})
            eager = c.get("failed_frames", 0)
            limit = f" ({c['limit_hits']} past the recompile limit)" if c.get("limit_hits") else ""
            why = "; ".join(f"{k} (x{v})" for k, v in list(c.get("reasons", {}).items())[:3])
            out.append(
                f"{m}: {COMPILE} at {threads} thread(s): {c.get('graphs', 0)} graph(s), "
                f"{c.get('graph_breaks', 0)} graph break(s), {eager} frame(s) in eager{limit}"
                + (f"; {why}" if why else "")
            )
    return out


def variant_errors(run: RunFile) -> list[str]:
    """The MODEL@RUNTIME rows that failed (a module never called, outputs bit-identical to
    eager, a runtime that would not prepare)."""
    from mpbench.run.runtime_accuracy import SEPARATOR

    return [f"not scored: {e}" for e in run.errors if SEPARATOR in e.model]
