"""Cost tables from run records: the efficiency table (like the paper's Table 2) and the latency
tables (model x agent count, and the fitted terms).

**Efficiency** (one scene of N = the run's table agent count): Params (M), ADE (K=1, m, from the
accuracy suite), MACs (M) and GFLOPs (= 2 x MACs) by mpbench's corrected fvcore count, the GFLOPs
the paper's method prints (0.5 x fvcore's default MACs), p50 latency for torch eager and ONNX
Runtime on one thread, and how much of the MACs each library counter sees by default (fvcore,
torch's FlopCounterMode, thop). The paper's published rows follow in their own block, marked
*reported*.

**Latency**: p50 ms per model and agent count, one block per runtime and thread count; and the
terms: p50 = c0 + c1 N + c2 N^2, p50 = overhead + FLOPs / rate, the ratio of p50 to the compute
floor (FLOPs / single-thread GEMM peak) and batched throughput.
"""

from __future__ import annotations

from mpbench.report import sessions
from mpbench.report.layout import Table
from mpbench.report.lookup import (
    FELL_BACK_MARK,
    MISSING,
    REMEASURED_MARK,
    find,
    fmt,
    latency_cell,
    models_of,
    pick,
    run_errors,
    runtime_settings,
    sweep_outliers,
    table_agents,
    unstable_notes,
)
from mpbench.report.measured import measured_text
from mpbench.run.records import Record, RunFile

RAW = (("fvcore-raw", "fvcore"), ("torch-raw", "FlopCounterMode"), ("thop", "thop"))
#: The runtimes of the efficiency table's p50 columns, in order.
LATENCY_COLUMNS = ("torch-eager", "onnxruntime", "predict")
#: The suites an efficiency row reads: its ADE, its counts, its timings.
EFFICIENCY_KINDS = ("accuracy", "complexity", "latency")


def _throughput(recs, model: str, fields: dict) -> str:
    """Batched scenes per second and the batch they were timed at, marked where re-measured
    or where torch.compile fell back to eager."""
    r = find(recs, model, "throughput_sps", **fields)
    if r is None:
        return fmt(None, "")
    again = (pick(recs, model, "throughput_attempts", batch=r.batch, **fields) or 1) > 1
    eager = pick(recs, model, "throughput_fell_back", batch=r.batch, **fields)
    marks = (REMEASURED_MARK if again else "") + (FELL_BACK_MARK if eager else "")
    return f"{fmt(r.value, '.4g')}{marks} ({r.batch})"


def _raw_cell(recs: list[Record], model: str, counter: str, n: int) -> tuple[str, list]:
    """A library counter's default count at N: 'MACs (M) (coverage)', and its raw values."""
    macs = pick(recs, model, "macs", counter=counter, n_agents=n)
    cov = pick(recs, model, "coverage", counter=counter, n_agents=n)
    if macs is None:
        return MISSING, [None, None]
    share = "share unknown" if cov is None else f"{100 * cov:.0f} %"
    return f"{macs / 1e6:.3f} ({share})", [macs, cov]


def bank_notes(run: RunFile) -> list[str]:
    """What the models without parameters store instead (the nearest-neighbour banks)."""
    out = []
    for m, d in run.details.get("complexity", {}).items():
        p = d.get("params", {}) if isinstance(d, dict) else {}
        if p.get("total") == 0 and p.get("note"):
            out.append(f"{m}: {p['note']}")
    return out


def efficiency_table(run: RunFile, reported: bool = True) -> Table:
    """The Table 2-like efficiency table; the paper's rows in their own block if `reported`."""
    n = table_agents(run)
    recs = run.records
    outliers = sweep_outliers(recs)
    headers = [
        "Model",
        "Input",
        "Params (M)",
        "ADE K=1 (m)",
        f"MACs (M), N={n}",
        f"GFLOPs, N={n}",
        "GFLOPs by the paper's method",
        "eager p50 (ms)",
        "ORT p50 (ms)",
        "predict p50 (ms)",
        *(f"{label} default: MACs (M) (sees)" for _, label in RAW),
    ]
    rows, raw = [], []
    models = models_of(run, "complexity", "latency")
    for m in models:
        params = pick(recs, m, "params", kind="complexity")
        macs = pick(recs, m, "macs", counter="fvcore", n_agents=n)
        lat = dict(threads=1, n_agents=n, batch=1)
        values = [
            None if params is None else params / 1e6,
            pick(recs, m, "ADE", kind="accuracy", k=1),
            None if macs is None else macs / 1e6,
            None if macs is None else 2 * macs / 1e9,
            pick(recs, m, "gflops_paper_method", counter="fvcore-raw", n_agents=n),
            pick(recs, m, "latency_p50_ms", runtime="torch-eager", **lat),
            pick(recs, m, "latency_p50_ms", runtime="onnxruntime", **lat),
            pick(recs, m, "latency_p50_ms", runtime="predict", **lat),
        ]
        specs = (".4f", ".2f", ".3f", ".4f", ".5f", ".3f", ".3f", ".3f")
        cells = [fmt(v, s) for v, s in zip(values, specs, strict=True)]
        cells[5:8] = [
            latency_cell(recs, m, ".3f", outliers, runtime=r, **lat) for r in LATENCY_COLUMNS
        ]
        counted = [_raw_cell(recs, m, c, n) for c, _ in RAW]
        input_kind = run.models.get(m, {}).get("input_kind") or MISSING
        rows.append([m, input_kind, *cells, *(c for c, _ in counted)])
        flat = values + [v for _, vs in counted for v in vs]
        raw.append([m, input_kind, *("" if v is None else repr(v) for v in flat)])
    from mpbench.report.paper import EFFICIENCY_CITATION, REPORTED_EFFICIENCY

    published = [
        [r.model, MISSING, f"{r.params_m:g}", f"{r.ade:.2f}", MISSING, f"{r.gflops:g}"]
        + [MISSING] * (len(headers) - 6)
        for r in (REPORTED_EFFICIENCY if reported else ())
    ]
    caption = (
        f"Efficiency, one scene of {n} agents (B = 1). "
        + measured_text(run, models=models, scored="ADE (this run's accuracy suite) scored on")
        + " MACs: mpbench's count (fvcore with "
        "mpbench's op rules; torch's FlopCounterMode with the same rules and the analytic count "
        "agree within 1 %); GFLOPs = 2 x MACs. 'By the paper's method': 0.5 x fvcore's default "
        "MACs, as the paper's script printed. '... default': what a library counter reports "
        "as it ships, and the share of mpbench's MACs it sees (thop adds elementwise extras of "
        "its own, so its count can exceed mpbench's while it misses attention). Latency: p50 "
        "of one call, 1 thread: the module on torch eager and ONNX Runtime; 'predict' the whole "
        "contract call, features and goal points included."
    )
    csv_headers = headers[:10] + [
        f"{label} default {x}" for _, label in RAW for x in ("MACs", "sees")
    ]
    table = Table(
        caption,
        headers,
        rows,
        align=["left", "left"] + ["right"] * (len(headers) - 2),
        reported=published,
        reported_label=f"{EFFICIENCY_CITATION}; Argoverse 1 test set, published figures, not "
        "measured by mpbench (the paper gives FLOPs, as GFLOPs = 2 x GMACs of fvcore)",
        notes=bank_notes(run)
        + unstable_notes(run, (c for row in rows for c in row))
        + run_errors(run, ("complexity", "latency"), "not measured")
        + static_notes(run),
        raw=raw,
        csv_headers=csv_headers,
    )
    origin = [sessions.row_sessions(recs, m, EFFICIENCY_KINDS) for m in models]
    return sessions.attach(table, run, origin)


def latency_table(run: RunFile) -> Table:
    """p50 ms per model (rows) and agent count (columns), a row per runtime and threads."""
    cell_metrics = ("latency_p50_ms", "latency_unstable", "latency_attempts", "latency_fell_back")
    recs = [r for r in run.records if r.kind == "latency" and r.metric in cell_metrics]
    outliers = sweep_outliers(recs)
    ns = sorted({r.n_agents for r in recs if r.batch == 1 and r.metric == "latency_p50_ms"})
    rows, origin = [], []
    for runtime, threads in runtime_settings(run):
        for m in models_of(run, "latency"):
            f = dict(runtime=runtime, threads=threads)
            cells = [latency_cell(recs, m, ".3g", outliers, n_agents=n, **f) for n in ns]
            if all(c == MISSING for c in cells):
                continue
            rows.append([m, runtime, str(threads), *cells])
            origin.append(sessions.row_sessions(recs, m, ("latency",), **f))
    counts = ", ".join(map(str, ns))
    caption = (
        f"Latency of one scene of N agents, N = {counts} (p50, ms; p90 / p99 / IQR / peak "
        "memory in run.json), "
        "the model's module on each runtime (torch eager under inference_mode, torch.compile, "
        "ONNX Runtime fp32 and int8, torch int8), 'predict' the whole contract call on a "
        "synthetic scene (features and goal points included). " + _models_text(run)
    )
    headers = ["Model", "Runtime", "Threads", *(f"N={n}" for n in ns)]
    notes = _parity_notes(run) + unstable_notes(run, (c for row in rows for c in row))
    notes += static_notes(run) + run_errors(run, ("latency",), "not measured")
    return sessions.attach(Table(caption, headers, rows, notes=notes), run, origin)


def static_notes(run: RunFile) -> list[str]:
    """A line naming the models and runtimes whose ONNX graphs had static shapes (one per
    agent count, `--onnx-shapes static`), as the latency suite recorded them; [] for none."""
    from mpbench.profile.runtimes.ort_static import STATIC_NOTE

    which: dict[str, list[str]] = {}
    for m in models_of(run, "latency"):
        found = (run.details.get("latency", {}).get(m) or {}).get("runtimes") or {}
        for runtime, d in found.items():
            if isinstance(d, dict) and d.get("onnx_shapes") == "static":
                which.setdefault(runtime, []).append(m)
    if not which:
        return []
    parts = "; ".join(f"{rt} of {', '.join(ms)}" for rt, ms in which.items())
    return [f"{STATIC_NOTE} (--onnx-shapes static): {parts}"]


def few_points_notes(run: RunFile) -> list[str]:
    """A line per model timed at fewer agent counts than a fit of p50 against N needs."""
    from mpbench.profile.settings import MIN_FIT_POINTS

    out = []
    for m in models_of(run, "latency"):
        ns = sorted(
            {
                r.n_agents
                for r in run.records
                if r.model == m and r.kind == "latency" and r.metric == "latency_p50_ms"
                and r.batch == 1 and r.n_polylines is None
            }
        )  # fmt: skip
        if 0 < len(ns) < MIN_FIT_POINTS:
            out.append(
                f"{m}: not fitted, timed at N = {', '.join(map(str, ns))} only; a fit needs "
                f"at least {MIN_FIT_POINTS} agent counts (--agents)"
            )
    return out


def _models_text(run: RunFile) -> str:
    """The latency tables' account of the models timed: their task, data, fit and weights."""
    return measured_text(
        run, models=models_of(run, "latency"), scored="Models of the run scored on"
    )


#: Parity records: this suite's, and the ONNX-only name of runs before the runtime registry.
PARITY_METRICS = {"parity_max_abs_m": None, "onnx_parity_max_abs_m": "onnxruntime"}


def _parity_notes(run: RunFile) -> list[str]:
    """Per torch model and checked runtime, its largest |runtime - torch eager| over the
    checked agent counts ("matches" for exact runtimes, "differs" for the others)."""
    out = []
    exact = _exactness(run)
    for m in models_of(run, "latency"):
        by_runtime: dict[str, list[Record]] = {}
        for r in run.records:
            if r.model == m and r.metric in PARITY_METRICS:
                runtime = r.runtime or PARITY_METRICS[r.metric]
                by_runtime.setdefault(runtime, []).append(r)
        for runtime, recs in by_runtime.items():
            ns = ", ".join(str(r.n_agents) for r in recs)
            worst = max(r.value for r in recs)
            verb = "matches torch eager within" if exact.get(runtime, True) else "differs by up to"
            out.append(f"{m}: {runtime} {verb} {worst:.1e} m at N = {ns}")
    return out


def _exactness(run: RunFile) -> dict[str, bool]:
    """Runtime -> exact, as the latency suite recorded it in the run's details."""
    out = {}
    for d in run.details.get("latency", {}).values():
        for runtime, found in (d.get("runtimes") or {}).items() if isinstance(d, dict) else ():
            out[runtime] = bool(found.get("exact", True))
    return out


def latency_terms_table(run: RunFile) -> Table:
    """The fitted terms, floor ratios and throughput per model, runtime and threads."""
    recs = [r for r in run.records if r.kind == "latency"]
    n_tab = table_agents(run)
    n_max = max((r.n_agents or 0 for r in recs), default=0)
    headers = [
        "Model",
        "Runtime",
        "Threads",
        "c0 (ms)",
        "c1 (µs/agent)",
        "c2 (µs/agent²)",
        "R²",
        "overhead (ms)",
        "GFLOP/s",
        "R² (FLOPs)",
        f"p50 / floor, N={n_tab}",
        f"p50 / floor, N={n_max}",
        "scenes/s (batch)",
        f"peak MB / call, N={n_max}",
    ]
    rows, origin = [], []
    for runtime, threads in runtime_settings(run, "fit_r2"):
        for m in models_of(run, "latency"):
            f = dict(runtime=runtime, threads=threads)
            c0 = pick(recs, m, "fit_c0_ms", **f)
            if c0 is None:
                continue
            us = [pick(recs, m, k, **f) for k in ("fit_c1_ms_per_agent", "fit_c2_ms_per_agent2")]
            rows.append(
                [
                    m,
                    runtime,
                    str(threads),
                    fmt(c0, ".3f"),
                    *(fmt(None if u is None else 1e3 * u, ".3g") for u in us),
                    fmt(pick(recs, m, "fit_r2", **f), ".3f"),
                    fmt(pick(recs, m, "fit_overhead_ms", **f), ".3f"),
                    fmt(pick(recs, m, "fit_gflops_per_s", **f), ".3g"),
                    fmt(pick(recs, m, "fit_flops_r2", **f), ".3f"),
                    fmt(pick(recs, m, "floor_ratio", n_agents=n_tab, **f), ".0f"),
                    fmt(pick(recs, m, "floor_ratio", n_agents=n_max, **f), ".0f"),
                    _throughput(recs, m, f),
                    fmt(pick(recs, m, "latency_peak_mem_mb", n_agents=n_max, batch=1, **f), ".3g"),
                ]
            )
            origin.append(sessions.row_sessions(recs, m, ("latency",), **f))
    gemm = run.details.get("latency", {}).get("machine", {}).get("gemm", {})
    peak = gemm.get("best_gflops")
    caption = (
        "Latency terms: p50 fitted against the agent count N (weighted least squares, relative "
        "errors) and against FLOPs (overhead + FLOPs / rate). Floor = FLOPs / this machine's "
        f"single-thread fp32 GEMM peak ({fmt(peak, '.1f')} GFLOP/s, measured in the same run); "
        "p50 / floor is how far a call is from the hardware limit (per-operator overhead "
        "dominates where it is large). " + _models_text(run)
    )
    notes = unstable_notes(run, (c for row in rows for c in row)) + few_points_notes(run)
    notes += static_notes(run)
    return sessions.attach(Table(caption, headers, rows, notes=notes), run, origin)
