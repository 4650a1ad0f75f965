"""Accuracy rows of the runtimes that are not exact: `MODEL@RUNTIME`.

An int8 runtime changes a model's predictions, so what it buys in speed (the latency suite) has
an accuracy cost. For each torch model and each non-exact runtime that runs on the CPU and
applies to it, the evaluated split is predicted through the runtime - the model's own `encode`
and decoding, its module swapped for the prepared engine (`runtimes.as_module.through_engine`) -
and scored as the accuracy suite scores a model, under the name `MODEL@RUNTIME`; its model meta
is the base model's with `base_model`, `runtime` and `exact`. A model with several checkpoints
(seeds) gets each prepared and scored, and the variant's row is their mean and std, as the
model's own row is. Like every model, a variant
already in the run is skipped, so a killed run resumes; a runtime that does not apply (nothing
to quantise) is said and skipped, one that fails is a RunError of the variant. So is one whose
rows would be the model's own under another name (`unchanged`): a `predict` that never called
the module swapped in, or a runtime whose outputs were bit-identical to eager's at its parity
points and on the first batch of the split - never an "accuracy change 0.000".
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

from mpbench.core.contract import TorchPredictor
from mpbench.core.errors import MpbenchError
from mpbench.core.log import say
from mpbench.run.chunks import BATCH
from mpbench.run.context import RunContext, model_meta
from mpbench.run.records import Record, RunError
from mpbench.run.scored import terms_records

SEPARATOR = "@"
#: The `details` key of the variants' preparation (export, quantisation, difference from eager).
DETAILS = "runtime-accuracy"


def variant_name(model: str, runtime: str) -> str:
    """`MODEL@RUNTIME`: the name the accuracy rows of `model` on `runtime` are recorded under."""
    return f"{model}{SEPARATOR}{runtime}"


def scored_runtimes(runtimes: Sequence[str] | None = None) -> list[str]:
    """Of `runtimes` (None: every registered one), those not exact that run on the CPU."""
    from mpbench.profile.runtimes import check_runtimes, get_runtime

    chosen = [get_runtime(r) for r in check_runtimes(runtimes)]
    return [s.name for s in chosen if not s.exact and "cpu" in s.devices]


def _variant(ctx: RunContext, name: str, model, runtime: str, workdir: Path, shapes: str):
    """Prepare `runtime` for `model` (ONNX exported `shapes`: static, a graph per chunk shape)
    and score the split through it: (records, meta, details) of the variant, or None if it
    does not apply or failed (said, or recorded as a RunError)."""
    from mpbench.core.env import usable_cores
    from mpbench.profile.runtimes import RuntimeUnavailable, prepare_runtime
    from mpbench.profile.runtimes.as_module import through_engine
    from mpbench.profile.settings import ExportShapes

    ev, vname = ctx.ev, variant_name(name, runtime)
    try:
        engine = prepare_runtime(
            runtime, model, workdir / name, threads=(usable_cores(),), shapes=ExportShapes(shapes)
        )
    except RuntimeUnavailable as e:
        say(f"{vname}: not scored, {e}")
        return None
    except Exception as e:
        why = str(e) if isinstance(e, MpbenchError) else f"{type(e).__name__}: {e}"
        ctx.fail(RunError(vname, None, f"cannot prepare {runtime}: {why}"))
        return None
    meta = {**model_meta(name, model), "base_model": name, "runtime": runtime, "exact": False}
    if "onnx_shapes" in engine.details:  # how an ONNX runtime exported (`--onnx-shapes`)
        meta["onnx_shapes"] = engine.details["onnx_shapes"]
    # an engine (an ONNX Runtime session) does not pickle: scored in this process
    proxy = through_engine(model, engine)
    done = ctx.score(proxy, vname, meta["modes"], BATCH, workers=1)
    if done is None:
        return None
    why = unchanged(proxy.module, engine.details, runtime)
    if why is not None:
        ctx.fail(RunError(vname, None, why))
        return None
    terms, predict_s = done
    records = terms_records(vname, terms, ev.split, ctx.settings)
    records.append(Record(vname, "predict_s", predict_s, None, ev.split, len(ev.scenes)))
    return records, meta, {"prepare_s": engine.prepare_s, **engine.details}


def _bit_identical(details: dict) -> bool:
    """Whether the preparation's comparison with eager (`vs_eager`) found no difference at
    any of its points."""
    points = (details.get("vs_eager") or {}).get("points") or []
    keys = ("traj_max_abs_m", "logits_max_abs")
    return bool(points) and all(p.get(k) == 0.0 for p in points for k in keys)


def unchanged(module, details: dict, runtime: str) -> str | None:
    """Why a variant's rows would be its model's own (one line), or None: the swapped-in
    `module` (`as_module.EngineModule`) never called, or outputs bit-identical to eager."""
    if module.calls == 0:
        return (
            f"{runtime} not scored: predict never called the module swapped for {runtime} "
            "(the rows would be the fp32 model's)"
        )
    if _bit_identical(details) or module.identical:
        where = "at every parity point" if _bit_identical(details) else "on the first batch"
        return (
            f"{runtime} not scored: its outputs are bit-identical to torch eager {where} "
            "(the rows would be the fp32 model's)"
        )
    return None


def _score_variant(ctx: RunContext, name: str, runtime: str, workdir: Path, shapes: str) -> None:
    """Record `MODEL@RUNTIME`: of the run's model, or, for a model with several checkpoints
    (`RunContext.replicates`), the mean and std over them as its accuracy row is."""
    from mpbench.run.accuracy import over_checkpoints

    vname = variant_name(name, runtime)
    checkpoints = ctx.replicates(name)
    if not checkpoints:
        done = _variant(ctx, name, ctx.create(name), runtime, workdir, shapes)
        if done is not None:
            records, meta, details = done
            ctx.run.add(records, {vname: meta}, details={DETAILS: {vname: details}})
        return
    done = over_checkpoints(
        checkpoints,
        lambda ckpt: _variant(
            ctx, name, ctx.create(name, ckpt), runtime, workdir / ckpt.stem, shapes
        ),
    )
    if done is not None:
        records, meta, per_seed = done
        ctx.run.add(records, {vname: meta}, details={DETAILS: {vname: per_seed}})


def runtime_accuracy_suite(
    ctx: RunContext,
    names: Sequence[str],
    runtimes: Sequence[str] | None = None,
    onnx_shapes: str = "dynamic",
) -> None:
    """Score `MODEL@RUNTIME` for each torch model of `names` and each non-exact runtime of
    `runtimes` (None: all) not yet in the run, ONNX runtimes exporting `onnx_shapes`."""
    from mpbench.models.registry import cost_only

    chosen = scored_runtimes(runtimes)
    if not chosen:
        return
    with tempfile.TemporaryDirectory(prefix="mpbench-runtime-accuracy-") as workdir:
        for name in (n for n in names if not cost_only(n)):
            todo = [r for r in chosen if not ctx.run.done(variant_name(name, r))]
            for r in chosen:
                if r not in todo:
                    say(f"{variant_name(name, r)}: already in {ctx.run.path}, skipped")
            if not todo:
                continue
            try:
                model = ctx.create(name)
            except Exception:  # the accuracy suite recorded why
                continue
            if not isinstance(model, TorchPredictor):
                continue
            for runtime in todo:
                _score_variant(ctx, name, runtime, Path(workdir), onnx_shapes)
