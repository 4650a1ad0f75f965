"""The latency suite: time of one scene of N agents per model and runtime, records of kind
"latency".

Runtimes (`runtime` field): every runtime of the registry (`mpbench.profile.runtimes`) that
applies to the model, or those of `CostSettings.runtimes` - torch-eager, torch-compile,
onnxruntime, onnxruntime-int8, torch-int8 - each timed on the model's module at 1 thread and all
cores, plus "predict": the whole contract call `predict([scene])` on a synthetic scene of N
agents, 1 thread (feature encoding and goal points for torch models, the whole model for numpy
ones, which have no module and so no other runtime). A runtime that fails to prepare (an export
the exporter refuses, an exact runtime that differs from eager) or does not apply (nothing to
quantise) costs its own rows only: a RunError says why. Its preparation (export, compile,
quantise) is timed apart: a `prepare_s` record per runtime, and its account in
`details["latency"][model]["runtimes"][runtime]` (exactness, parity, compile times by shape).

The systems of one thread setting are interleaved in one measurement (`time_interleaved`), so
their ratios come from the same minutes of the machine; a cell with an unstable system is
measured again whole (`latency_attempts` > 1, every attempt in
`details["latency"][model]["remeasured"]`). Per (runtime, threads, N): p50 / p90 /
p99 / IQR / mean / min (ms) and the peak resident memory one call adds (MB); for torch-compile,
`latency_fell_back` (1 where a frame of the compiled module has run in eager: never quoted as
compiled) and `latency_recompiles` (graphs compiled while timed: the cell is then unstable), and
per thread count dynamo's `compile_graphs`, `compile_graph_breaks`, `compile_failed_frames`
and `compile_limit_hits` (their reasons and torch's warnings in the details), and per model
`compile_warnings`, the warnings torch gave, which go to `OUT/compile.log`, not the output
(`mpbench.run.cost.compile_log`). A model timed at fewer agent counts than asked (a run resumed
with other `--agents`) is timed again at all of them (`_sweeps`). Per model and
runtime: batched throughput (`throughput_sps`, scenes per second at `THROUGHPUT_BATCH` scenes of
`TABLE_AGENTS` agents, fewer for a slow module: `throughput_batch`), the fit of p50 against N
(c0 + c1 N + c2 N^2) and, for torch models, against FLOPs (overhead + FLOPs / rate), and per N
the compute floor (FLOPs / this machine's single-thread GEMM peak, measured at the start of the
suite) and the ratio of p50 to it; per checked runtime, its largest difference from eager
(`parity_max_abs_m`, `parity_logits_max_abs`).
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from pathlib import Path

from mpbench.core.contract import TorchPredictor
from mpbench.core.device import device_label, place, resolve_device
from mpbench.core.env import usable_cores
from mpbench.core.errors import MpbenchError
from mpbench.core.log import say
from mpbench.profile.settings import (
    MIN_FIT_POINTS,
    REFERENCE_COUNTER,
    SCENE_SEED,
    STATIC,
    THROUGHPUT_BATCH,
    THROUGHPUT_CALL_S,
    CostSettings,
    ExportShapes,
)
from mpbench.run.context import RunContext, model_meta
from mpbench.run.cost.compile_log import log_warnings
from mpbench.run.cost.map_sweep import map_latency_records
from mpbench.run.records import Record, RunError

KIND = "latency"
PREDICT = "predict"
STATS = ("p50_ms", "p90_ms", "p99_ms", "iqr_ms", "mean_ms", "min_ms", "peak_mem_mb", "spread",
         "drift")  # fmt: skip
#: Counts and flags of a cell, recorded as floats (`latency_unstable` 0 or 1).
COUNTS = ("reps", "attempts", "unstable")
#: What a compiler did in a cell (`Engine.timed`): `latency_fell_back` 1 where a frame of the
#: compiled module has run in eager (never quoted as compiled), `latency_recompiles` graphs
#: compiled during the timed calls.
CELL_ACCOUNT = {"latency_fell_back": "fell_back", "latency_recompiles": "recompiles"}
#: Per compiled runtime and thread count, dynamo's counts over all its calls: record -> key.
COMPILE_COUNTS = {
    "compile_graphs": "graphs",
    "compile_graph_breaks": "graph_breaks",
    "compile_failed_frames": "failed_frames",
    "compile_limit_hits": "limit_hits",
}


def _why(e: Exception) -> str:
    return str(e) if isinstance(e, MpbenchError) else f"{type(e).__name__}: {e}"


class _Model:
    """One model prepared for timing: an engine per runtime that applies to it. A runtime that
    fails or does not apply costs its own rows only: `errors` says why, per runtime."""

    def __init__(self, ctx: RunContext, name: str, workdir: Path, settings: CostSettings, sweep=()):
        from mpbench.profile.runtimes import RuntimeUnavailable, check_runtimes, prepare_runtime

        static = settings.onnx_shapes == STATIC  # a graph per agent count of the sweep
        shapes = ExportShapes(settings.onnx_shapes, tuple(sweep) if static else ())

        self.name, self.ctx = name, ctx
        self.model = ctx.create(name)
        ctx.fit(self.model, name, KIND)
        self.torch = isinstance(self.model, TorchPredictor)
        self.engines: dict = {}
        self.remeasured: list[dict] = []  #: cells measured more than once (`_note_attempts`)
        self.errors: dict[str, str] = {}  #: runtime -> why it was not timed
        self.unavailable: dict[str, str] = {}  #: of those, runtimes that do not apply
        device = resolve_device(settings.device)
        self.device = device if self.torch else None  #: numpy models run on the CPU
        for runtime in check_runtimes(settings.runtimes) if self.torch else ():
            say(f"{name}: preparing {runtime}")
            try:
                self.engines[runtime] = prepare_runtime(
                    runtime, self.model, workdir / name, device, _threads(), shapes
                )
            except Exception as e:
                why = _why(e).removeprefix(f"{runtime}: ")
                self.errors[runtime] = f"{runtime} not timed: {why}"
                if isinstance(e, RuntimeUnavailable):
                    self.unavailable[runtime] = why
        place(self.model, self.device, name)  # `predict` too, after the exports (on the CPU)

    def systems(self, inputs: tuple, threads: int, scene) -> tuple[dict, dict]:
        """The calls timed together at `threads` threads, and their memory stand-ins."""
        calls: dict[str, Callable] = {}
        memory: dict[str, Callable] = {}
        for runtime, engine in self.engines.items():
            calls[runtime] = engine.bind(inputs, threads)
            stand_in = engine.memory(inputs)
            if stand_in is not None:
                memory[runtime] = stand_in
        if threads == 1:
            maps = self.ctx.maps
            calls[PREDICT] = lambda: self.model.predict([scene], maps)
        return calls, memory

    def prepare_records(self) -> list:
        """Per runtime, its preparation seconds and, for a compiler, the seconds of the
        compiles that new input shapes cost after it (`recompile_s`)."""
        common = dict(k=None, split="", n=1, kind=KIND)
        out = []
        for runtime, engine in self.engines.items():
            out.append(Record(self.name, "prepare_s", engine.prepare_s, runtime=runtime, **common))
            if "recompile_s" in engine.details:
                seconds = engine.details["recompile_s"]
                out.append(Record(self.name, "recompile_s", seconds, runtime=runtime, **common))
        return out

    def parity_records(self) -> list:
        """Per runtime checked against eager, its largest differences at each agent count."""
        out = []
        for runtime, engine in self.engines.items():
            checked = engine.details.get("parity") or engine.details.get("vs_eager") or {}
            for p in checked.get("points", ()):
                common = dict(k=None, split="", n=1, kind=KIND, n_agents=p["n_agents"])
                for metric, key in (
                    ("parity_max_abs_m", "traj_max_abs_m"),
                    ("parity_logits_max_abs", "logits_max_abs"),
                ):
                    out.append(Record(self.name, metric, p[key], runtime=runtime, **common))
        return out

    def cell(self, systems: dict, memory: dict, inputs: tuple, threads: int, timing) -> tuple:
        """One cell: `systems` timed together at `threads` threads (`time_interleaved`), and
        per runtime what it did meanwhile (`Engine.timed`, where it says something): a cell in
        which torch.compile compiled is marked unstable (its calls timed a compile)."""
        from mpbench.profile.timing import thread_limit, time_interleaved

        with thread_limit(threads), contextlib.ExitStack() as stack:
            said = {
                rt: stack.enter_context(e.timed(inputs, threads))
                for rt, e in self.engines.items()
                if rt in systems
            }
            stats = time_interleaved(systems, timing, memory or None, device=self.device)
        said = {rt: a for rt, a in said.items() if a}
        for rt, a in said.items():
            if a.get("recompiles"):
                stats[rt] = replace(stats[rt], unstable=True)
        return stats, said

    def compile_records(self) -> list:
        """Per compiled runtime and thread count, what dynamo did over all its calls."""
        out = []
        for runtime, engine in self.engines.items():
            for threads, region in engine.account().get("regions", {}).items():
                common = dict(k=None, split="", n=1, kind=KIND, runtime=runtime)
                for metric, key in COMPILE_COUNTS.items():
                    value = float(region["counts"][key])
                    out.append(Record(self.name, metric, value, threads=int(threads), **common))
        return out

    def details(self) -> dict:
        """Per runtime: its exactness and preparation (and what a compiler did), or why it was
        not timed; the cells measured more than once, every attempt."""
        from mpbench.profile.runtimes import get_runtime

        out = {}
        for runtime, engine in self.engines.items():
            out[runtime] = {"exact": engine.exact, "prepare_s": engine.prepare_s, **engine.details}
            if engine.account():
                out[runtime]["dynamo"] = engine.account()
        for runtime, why in self.errors.items():
            key = "unavailable" if runtime in self.unavailable else "error"
            out[runtime] = {"exact": get_runtime(runtime).exact, key: why}
        return {"runtimes": out, "remeasured": self.remeasured}


def _threads() -> tuple[int, ...]:
    """The thread counts every system is timed at: 1 and every usable core."""
    return tuple(sorted({1, usable_cores()}))


def _stat_records(
    name: str, runtime: str, threads: int, n: int, batch: int, stats, device=None, said=None
) -> list:
    """A cell's `latency_*` records: its STATS and COUNTS, and what the runtime `said` of it
    (CELL_ACCOUNT; `device`: where it ran)."""
    common = dict(k=None, split="", n=1, kind=KIND, n_agents=n, runtime=runtime, threads=threads)
    common |= dict(batch=batch, device=device_label(device))
    found = asdict(stats)
    values = {f"latency_{s}": float(found[s]) for s in (*STATS, *COUNTS)}
    values |= {m: float(said[k]) for m, k in CELL_ACCOUNT.items() if said and k in said}
    return [Record(name, metric, value, **common) for metric, value in values.items()]


def _note_attempts(m: _Model, stats: dict, **cell) -> None:
    """A cell measured more than once: every system's attempts (each in brief), in the
    model's details (`remeasured`)."""
    first = next(iter(stats.values()), None)
    if first is None or first.attempts < 2:
        return
    systems = {rt: [*st.earlier, st.summary()] for rt, st in stats.items()}
    m.remeasured.append({**cell, "attempts": first.attempts, "systems": systems})


def _fit_records(name: str, per_n: dict, flops: dict[int, float]) -> list:
    """Fits of p50 against N and FLOPs, per (runtime, threads)."""
    from mpbench.profile.fit import fit_flops, fit_quadratic

    out = []
    for (runtime, threads), by_n in per_n.items():
        ns = sorted(by_n)
        if len(ns) < MIN_FIT_POINTS:  # the latency tables say so (`report.cost_tables`)
            continue
        p50 = [by_n[n].p50_ms for n in ns]
        common = dict(k=None, split="", n=len(ns), kind=KIND, runtime=runtime, threads=threads)
        q = fit_quadratic(ns, p50)
        out += [
            Record(name, "fit_c0_ms", q.c0, **common),
            Record(name, "fit_c1_ms_per_agent", q.c1, **common),
            Record(name, "fit_c2_ms_per_agent2", q.c2, **common),
            Record(name, "fit_r2", q.r2, **common),
        ]
        if flops and runtime != PREDICT:
            f = fit_flops([flops[n] for n in ns], p50)
            out += [
                Record(name, "fit_overhead_ms", f.overhead_ms, **common),
                Record(name, "fit_gflops_per_s", f.gflops_per_s, **common),
                Record(name, "fit_flops_r2", f.r2, **common),
            ]
    return out


def _floor_records(name: str, per_n: dict, flops: dict[int, float], peak) -> list:
    from mpbench.profile.floor import floor_ms

    out = []
    for (runtime, threads), by_n in per_n.items():
        for n, stats in by_n.items():
            if n not in flops:
                continue
            floor = floor_ms(flops[n], peak)
            common = dict(k=None, split="", n=1, kind=KIND, n_agents=n, threads=threads)
            out.append(Record(name, "floor_ms", floor, runtime=runtime, **common))
            ratio = stats.p50_ms / floor if floor > 0 else math.nan
            out.append(Record(name, "floor_ratio", ratio, runtime=runtime, **common))
    return out


def _flops(m: _Model, sweep: Sequence[int]) -> dict[int, float]:
    """FLOPs (2 x the reference MACs) per agent count: the complexity suite's records of this
    run where it has them, a count otherwise."""
    from mpbench.profile.counting import count_macs

    recorded = {
        r.n_agents: r.value
        for r in m.ctx.run.records
        if r.model == m.name and r.metric == "macs" and r.counter == REFERENCE_COUNTER
    }
    return {
        n: 2.0 * (recorded[n] if n in recorded else count_macs(m.model, n, REFERENCE_COUNTER).macs)
        for n in sweep
    }


def throughput_batch(one_scene_ms: float | None) -> int:
    """Scenes per call of the throughput measurement: THROUGHPUT_BATCH, or as many as fit in
    THROUGHPUT_CALL_S for a module whose one-scene call takes `one_scene_ms` (at least 1), so
    that a heavy model's throughput costs minutes, not hours."""
    if one_scene_ms is None or one_scene_ms <= 0:
        return THROUGHPUT_BATCH
    return max(1, min(THROUGHPUT_BATCH, int(THROUGHPUT_CALL_S * 1e3 / one_scene_ms)))


def _throughput(m: _Model, settings, timing, per_n: dict) -> list:
    """Scenes per second at `throughput_batch` scenes of TABLE_AGENTS agents: the module on
    each runtime (the scene repeated), `predict` on that many synthetic scenes."""
    from mpbench.profile.inputs import batched, scenes_of

    out = []
    n = settings.table_agents
    one = [by_n[n].p50_ms for (_, threads), by_n in per_n.items() if threads == 1 and n in by_n]
    batch = throughput_batch(max(one) if one else None)
    scenes = scenes_of(n, batch, SCENE_SEED, task=m.ctx.task)
    inputs = batched(m.model.example_inputs(n), batch) if m.torch else ()
    for threads in _threads():
        systems = {r: e.bind(inputs, threads) for r, e in m.engines.items()}
        if threads == 1:
            systems[PREDICT] = lambda: m.model.predict(scenes, m.ctx.maps)
        stats, said = m.cell(systems, {}, inputs, threads, timing)
        _note_attempts(m, stats, threads=threads, n_agents=n, batch=batch)
        for runtime, st in stats.items():
            common = dict(n_agents=n, runtime=runtime, threads=threads, batch=batch)
            common |= dict(device=device_label(m.device))
            values = {"throughput_sps": batch / (st.p50_ms / 1e3)}
            values |= {"throughput_attempts": float(st.attempts)}
            if runtime in said:
                values["throughput_fell_back"] = float(said[runtime]["fell_back"])
            for metric, value in values.items():
                out.append(Record(m.name, metric, value, None, "", batch, KIND, **common))
    return out


def _time_model(m: _Model, sweep, scenes: dict, settings, timing, peak) -> list:
    """Every record of one prepared model: the sweep per runtime and threads, the fits, the
    floor ratios, throughput, preparation times and parity."""
    per_n: dict = {}
    records = []
    for n in sweep:
        inputs = m.model.example_inputs(n) if m.torch else ()
        for threads in _threads():
            systems, memory = m.systems(inputs, threads, scenes[n])
            if not systems:
                continue
            stats, said = m.cell(systems, memory, inputs, threads, timing)
            _note_attempts(m, stats, threads=threads, n_agents=n, batch=1)
            for runtime, st in stats.items():
                per_n.setdefault((runtime, threads), {})[n] = st
                records += _stat_records(
                    m.name, runtime, threads, n, 1, st, m.device, said.get(runtime)
                )
    flops = _flops(m, sweep) if m.torch else {}
    records += _fit_records(m.name, per_n, flops)
    records += _floor_records(m.name, per_n, flops, peak)
    records += _throughput(m, settings, timing, per_n)
    return records + m.prepare_records() + m.parity_records() + m.compile_records()


def timed_counts(run, name: str) -> set[int]:
    """The agent counts at which the run has timed `name` (one scene, the synthetic sweep)."""
    return {
        r.n_agents
        for r in run.records
        if r.model == name and r.kind == KIND and r.metric == "latency_p50_ms" and r.batch == 1
        and r.n_polylines is None and r.n_agents is not None
    }  # fmt: skip


def _sweeps(ctx: RunContext, names: Sequence[str], sweep: tuple[int, ...]) -> dict:
    """Per model to time, its agent counts: `sweep` for one not yet timed; for one timed at
    fewer counts than `sweep` (a resumed run with other `--agents`), every count old and new,
    its earlier latency records dropped, so that its cells and fits come from one sitting."""
    out = {}
    for name in names:
        have = timed_counts(ctx.run, name)
        if not ctx.run.done(name, KIND):
            out[name] = sweep
        elif set(sweep) - have:
            more = sorted(set(sweep) - have)
            say(f"{name}: latency lacks N = {', '.join(map(str, more))}, timed again at all")
            ctx.run.forget({name}, (KIND,))
            out[name] = tuple(sorted(have | set(sweep)))
        else:
            say(f"{name}: {KIND} already in {ctx.run.path}, skipped")
    return out


def latency_suite(ctx: RunContext, names: Sequence[str], settings: CostSettings) -> None:
    """Time each of `names` not yet timed in the run at every count of its sweep."""
    from mpbench.profile.floor import gemm_peak
    from mpbench.profile.inputs import scenes_of
    from mpbench.profile.timing import FULL, QUICK, load_average, memory_method
    from mpbench.run.cost.marks import mark_thread_collapse

    run = ctx.run
    timing = QUICK if settings.quick else FULL
    todo = _sweeps(ctx, names, settings.latency_sweep())
    if not todo:
        return
    device = resolve_device(settings.device, "CostSettings.device")
    peak = gemm_peak(threads=1)
    machine = {
        "device": str(device),
        "gemm": asdict(peak),
        "timing": asdict(timing),
        "cores": usable_cores(),
        "memory_method": memory_method(),
        "loadavg_start": load_average(),
    }
    every = sorted({n for sweep in todo.values() for n in sweep})
    scenes = {n: scenes_of(n, 1, SCENE_SEED, task=ctx.task)[0] for n in every}
    with tempfile.TemporaryDirectory(prefix="mpbench-onnx-") as workdir:
        for name, sweep in todo.items():
            say(f"{name}: timing at {len(sweep)} agent counts")
            try:
                m = _Model(ctx, name, Path(workdir), settings, sweep)
                records = _time_model(m, sweep, scenes, settings, timing, peak)
                records += log_warnings(run.path.parent, name, m.engines)
                records = mark_thread_collapse(records, timing.thread_collapse_ratio)
                records += map_latency_records(m.model, name, settings)
            except Exception as e:
                msg = str(e) if isinstance(e, MpbenchError) else f"{type(e).__name__}: {e}"
                ctx.fail(RunError(name, None, msg, KIND))
                continue
            details = {"machine": machine, name: m.details()}
            errors = [RunError(name, None, why, KIND) for why in m.errors.values()]
            for why in m.errors.values():
                say(f"{name}: {why}")
            run.note_threads()
            meta = {name: model_meta(name, m.model)}
            run.add(records, meta, errors, details={KIND: details})
    machine["gemm_after"] = asdict(gemm_peak(threads=1))  # drift over the suite
    machine["loadavg_end"] = load_average()
    run.add([], details={KIND: {"machine": machine}})
