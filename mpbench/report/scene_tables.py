"""Tables of latency over a dataset's scenes and over map size.

**Latency over data** (`latency_data_table`, records of kind "latency-data"): per model and
runtime, p50 / p90 / p99 / max over the sampled scenes of each scene's p50, and the slowest
scene with its agents and map polylines.

**Map size** (`map_size_table`, the grid records of `mpbench.run.cost.map_sweep`): per
map-reading model, fvcore MACs (M) and each runtime's p50 (ms, 1 thread), a row per agent
count and a column per map polyline count.
"""

from __future__ import annotations

from mpbench.report import sessions
from mpbench.report.layout import Table
from mpbench.report.lookup import MISSING, fmt, models_of, pick, run_errors
from mpbench.report.measured import measured_text
from mpbench.run.records import RunFile

MAP_MACS, MAP_P50 = "map_macs", "map_latency_p50_ms"  #: `mpbench.run.cost.map_sweep`'s metrics
MAP_COUNTER = "fvcore"  #: the counter the map-size table and plot show

DATA_KIND = "latency-data"
#: The summary columns of the latency-data table: (record metric, header).
DATA_COLUMNS = (
    ("latency_p50_ms", "p50 (ms)"),
    ("latency_p90_ms", "p90 (ms)"),
    ("latency_p99_ms", "p99 (ms)"),
    ("latency_max_ms", "max (ms)"),
)


def data_runtimes(run: RunFile) -> list[str]:
    """The runtimes of the run's latency-data records, predict last."""
    found = dict.fromkeys(r.runtime for r in run.records if r.kind == DATA_KIND and r.runtime)
    return sorted(found, key=lambda rt: (rt == "predict", list(found).index(rt)))


def _worst_cell(run: RunFile, model: str, runtime: str) -> str:
    worst = run.details.get(DATA_KIND, {}).get(model, {}).get("worst", {}).get(runtime)
    if not worst:
        return MISSING
    w = worst[0]
    poly = "" if w.get("n_polylines") is None else f", {w['n_polylines']} polylines"
    return f"{w['scene_id']} ({w['n_agents']} agents{poly}): {w['ms']:.3f} ms"


def latency_data_table(run: RunFile) -> Table:
    """Per model and runtime, the percentiles over scenes and the worst scene."""
    recs = [r for r in run.records if r.kind == DATA_KIND and r.scene_id is None]
    sample = run.details.get(DATA_KIND, {}).get("sample", {})
    rows, origin = [], []
    for runtime in data_runtimes(run):
        for m in models_of(run, DATA_KIND):
            f = dict(runtime=runtime, threads=1)
            cells = [pick(recs, m, metric, **f) for metric, _ in DATA_COLUMNS]
            if all(c is None for c in cells):
                continue
            n = next((r.n for r in recs if r.model == m and r.runtime == runtime), None)
            worst = _worst_cell(run, m, runtime)
            rows.append([m, runtime, fmt(n, "d"), *(fmt(c, ".3f") for c in cells), worst])
            origin.append(sessions.row_sessions(recs, m, (DATA_KIND,), **f))
    caption = (
        f"Latency over the scenes of {sample.get('source', 'the run')} "
        f"(split {sample.get('split', run.header.split)}: {len(sample.get('scene_ids', []))} of "
        f"{sample.get('of_scenes', '?')} scenes, a sample seeded {sample.get('seed', '?')} where "
        f"more than {sample.get('bound', '?')}), one scene a call, 1 thread: each scene's p50 "
        "over a few interleaved calls, then percentiles over the scenes. 'predict' is the whole "
        "contract call (encoding included), the module runtimes the model on the scene's own "
        "encoded inputs. "
        + measured_text(run, models=models_of(run, DATA_KIND), scored="Models of the run scored on")
    )
    headers = ["Model", "Runtime", "Scenes", *(h for _, h in DATA_COLUMNS), "worst scene"]
    notes = _remeasured_notes(recs, models_of(run, DATA_KIND))
    notes += run_errors(run, (DATA_KIND,), "not measured")
    return sessions.attach(Table(caption, headers, rows, notes=notes), run, origin)


def _remeasured_notes(recs, models: list[str]) -> list[str]:
    """Per model, the scenes whose systems were measured more than once, all together."""
    out = []
    for m in models:
        r = next(
            (r for r in recs if r.model == m and r.metric == "latency_remeasured_scenes"), None
        )
        if r is not None and r.value > 0:
            out.append(
                f"{m}: {r.value:.0f} of {r.n} scenes re-measured (a system unstable: every system "
                "of the scene measured again, together; every attempt in run.json)"
            )
    return out


def map_grid(run: RunFile, model: str) -> tuple[list[int], list[int]]:
    """(agent counts, polyline counts) of `model`'s map-size records."""
    recs = [r for r in run.records if r.model == model and r.metric in (MAP_MACS, MAP_P50)]
    return sorted({r.n_agents for r in recs}), sorted({r.n_polylines for r in recs})


def map_measures(run: RunFile, model: str) -> list[tuple[str, str, dict]]:
    """(label, metric, fields) of each grid a map-reading model has: MACs, then p50 per
    runtime."""
    out = []
    if any(r.model == model and r.metric == MAP_MACS for r in run.records):
        out.append(("MACs (M)", MAP_MACS, {"counter": MAP_COUNTER}))
    runtimes = dict.fromkeys(
        r.runtime for r in run.records if r.model == model and r.metric == MAP_P50
    )
    out += [(f"p50 ms, {rt}", MAP_P50, {"runtime": rt, "threads": 1}) for rt in runtimes]
    return out


def map_models(run: RunFile) -> list[str]:
    """Models with map-size records, in the order recorded."""
    found = (r.model for r in run.records if r.metric in (MAP_MACS, MAP_P50))
    return list(dict.fromkeys(found))


def map_size_table(run: RunFile) -> Table:
    """Per map-reading model and measure, a row per agent count, a column per polyline count."""
    models = map_models(run)
    polylines = sorted({p for m in models for p in map_grid(run, m)[1]})
    rows, origin = [], []
    for m in models:
        agents = map_grid(run, m)[0]
        for label, metric, f in map_measures(run, m):
            scale = 1e-6 if metric == MAP_MACS else 1.0
            for n in agents:
                cells = [pick(run.records, m, metric, n_agents=n, n_polylines=p, **f)
                         for p in polylines]  # fmt: skip
                shown = [fmt(None if c is None else c * scale, ".3g") for c in cells]
                rows.append([m, label, str(n), *shown])
                kind = "complexity" if metric == MAP_MACS else "latency"
                origin.append(sessions.row_sessions(run.records, m, (kind,), metric=metric))
    caption = (
        "Cost against map size: one scene of N agents and M map polylines (V = the task's "
        "observed steps each), for the models that read map polylines; MACs by mpbench's "
        "corrected fvcore count (the analytic form agrees), p50 latency on 1 thread. The "
        "agent sweep of the latency and efficiency tables holds the example's default map "
        "fixed. " + measured_text(run, models=models, scored="Models of the run scored on")
    )
    headers = ["Model", "Measure", "Agents N", *(f"M={p}" for p in polylines)]
    return sessions.attach(Table(caption, headers, rows), run, origin)
