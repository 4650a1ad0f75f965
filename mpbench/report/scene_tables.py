"""Tables of latency over a dataset's scenes and over map size.

**Latency over data** (`latency_data_table`, records of kind "latency-data"): per model and
runtime, p50 / p90 / p99 / max over the sampled scenes of each scene's p50, and the slowest
scene with its agents and map polylines.
"""

from __future__ import annotations

from mpbench.records import RunFile
from mpbench.report import sessions
from mpbench.report.layout import Table
from mpbench.report.lookup import MISSING, fmt, models_of, pick, run_errors
from mpbench.report.measured import measured_text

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
    notes = run_errors(run, (DATA_KIND,), "not measured")
    return sessions.attach(Table(caption, headers, rows, notes=notes), run, origin)
