"""The complexity suite: parameters and MAC counts of every model, records of kind "complexity".

Per model: `params` and `params_trainable` (`mpbench.profile.params`; a model that learns a bank
instead of weights is fitted on the train split first, so the bank it stores is reported). Per
torch model, counter (`mpbench.profile.counting.COUNTERS`) and agent count: `macs` (one forward
pass of one scene, B = 1; FLOPs are 2 x MACs and tables say which they show) and `coverage` (the
share of the model's MACs the counter saw; NaN where an op it met has no rule anywhere, so the
share is unknown). The corrected counters ("fvcore", "torch", "analytic") run over the whole
agent sweep; the raw library counters ("fvcore-raw", "torch-raw", "thop") at a few agent counts,
enough to show their gaps. `gflops_paper_method` is what the paper's script printed: 0.5 x
fvcore's default MACs, labelled FLOPs. For a map-reading model (VectorNet) the agent sweep holds
its example map fixed; `mpbench.run.cost.map_sweep` adds the grid over agents x map polylines.

`details["complexity"][model]` keeps, per counter and agent count, the ops a counter had no rule
for (with the MACs they stand for where mpbench has a rule) and the free elementwise ops, and at
the table's agent count the per-op breakdown.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict

from mpbench.core.contract import TorchPredictor
from mpbench.core.errors import MpbenchError
from mpbench.core.log import say
from mpbench.profile.settings import REFERENCE_COUNTER, CostSettings
from mpbench.run.context import RunContext, model_meta
from mpbench.run.cost.map_sweep import map_complexity_records
from mpbench.run.records import Record, RunError

KIND = "complexity"
RAW_COUNTERS = ("fvcore-raw", "torch-raw", "thop")


def _agents(counter: str, settings: CostSettings) -> tuple[int, ...]:
    return settings.raw_sweep() if counter in RAW_COUNTERS else settings.sweep()


def count_records(
    model, name: str, settings: CostSettings, split: str, have: frozenset = frozenset()
) -> tuple[list, dict]:
    """The MAC records of a torch model over the sweep but the (counter, N) pairs of `have`
    (counted already), and their details."""
    from mpbench.profile.counting import COUNTERS, count_macs, paper_method_gflops

    records, details = [], {}
    for counter in COUNTERS:
        for n in (n for n in _agents(counter, settings) if (counter, n) not in have):
            try:
                c = count_macs(model, n, counter)
            except MpbenchError as e:  # e.g. no analytic form for this model
                details.setdefault("skipped", {})[counter] = str(e)
                break
            cov = math.nan if c.coverage is None else c.coverage
            common = dict(k=None, split=split, n=1, kind=KIND, n_agents=n, counter=counter)
            records.append(Record(name, "macs", float(c.macs), **common))
            records.append(Record(name, "coverage", cov, **common))
            if counter == "fvcore-raw":
                paper = paper_method_gflops(c)
                records.append(Record(name, "gflops_paper_method", paper, **common))
            entry = {
                "unsupported": c.unsupported,
                "unsupported_macs": c.unsupported_macs,
                "free": c.free,
            }
            if n == settings.table_agents:
                entry["by_op"] = c.by_op
            details.setdefault(counter, {})[str(n)] = entry
    return records, details


def counted(run, name: str) -> frozenset:
    """The (counter, N) pairs the run has MAC counts of `name` for (one scene, no map sweep)."""
    return frozenset(
        (r.counter, r.n_agents)
        for r in run.records
        if r.model == name and r.kind == KIND and r.metric == "macs" and r.n_polylines is None
    )


def _count_more(ctx: RunContext, name: str, settings: CostSettings, have: frozenset) -> None:
    """Count `name` at the agent counts of the sweep it lacks (a resumed run asking for other
    `--agents`): counts are exact, so those already there stand."""
    model = ctx.create(name)
    try:
        counts, more = count_records(model, name, settings, "", have)
    except Exception as e:
        ctx.fail(RunError(name, None, f"counting failed: {type(e).__name__}: {e}", KIND))
        return
    details = dict(ctx.run.details.get(KIND, {}).get(name, {}))
    for counter, entries in more.items():
        details[counter] = {**details.get(counter, {}), **entries}
    ctx.run.add(counts, {name: model_meta(name, model)}, details={KIND: {name: details}})


def complexity_suite(ctx: RunContext, names: Sequence[str], settings: CostSettings) -> None:
    """Count each of `names` not yet counted in the run, or not at every count of the sweep."""
    from mpbench.profile.params import parameter_summary

    run = ctx.run
    for name in names:
        if run.done(name, KIND):
            have = counted(run, name)
            lack = [n for n in settings.sweep() if (REFERENCE_COUNTER, n) not in have]
            if have and lack:
                say(f"{name}: counting MACs at the N it lacks: {', '.join(map(str, lack))}")
                _count_more(ctx, name, settings, have)
            else:
                say(f"{name}: complexity already in {run.path}, skipped")
            continue
        try:
            model = ctx.create(name)
            ctx.fit(model, name, KIND)
            params = parameter_summary(model)
        except Exception as e:
            msg = str(e) if isinstance(e, MpbenchError) else f"{type(e).__name__}: {e}"
            ctx.fail(RunError(name, None, msg, KIND))
            continue
        common = dict(k=None, split="", n=1, kind=KIND)
        records = [
            Record(name, "params", float(params.total), **common),
            Record(name, "params_trainable", float(params.trainable), **common),
        ]
        details: dict = {"params": asdict(params)}
        if isinstance(model, TorchPredictor):
            say(f"{name}: counting MACs at {len(settings.sweep())} agent counts")
            try:
                counts, more = count_records(model, name, settings, "")
            except Exception as e:
                ctx.fail(RunError(name, None, f"counting failed: {type(e).__name__}: {e}", KIND))
                continue
            records += counts
            records += map_complexity_records(model, name, settings)
            details.update(more)
        else:
            details["macs"] = "not a torch model: its MACs are not counted"
        run.note_threads()
        run.add(records, {name: model_meta(name, model)}, details={KIND: {name: details}})
