"""torch.compile's account of itself: a compiled module per thread count, so that switching
between counts recompiles nothing; a frame dynamo cannot trace (an LSTM) or one past the
recompile limit is a fallback to eager, kept for every later call; dynamo's warnings are
collected, not printed. Tiny models, compiled at a couple of shapes each."""

from __future__ import annotations

import pytest
import torch

from mpbench.profile.runtimes import prepare_runtime
from mpbench.profile.timing import thread_limit
from tests.profile.runtimes.tiny import TinyLstm, TinyModel

COMPILE = "torch-compile"


def _timed(engine, n_agents: int, threads: int, calls: int = 2) -> dict:
    """What the engine says of `calls` calls at `threads` threads, as the latency suite times."""
    model_inputs = engine.inputs(n_agents)
    call = engine.bind(model_inputs, threads)
    with thread_limit(threads), engine.timed(model_inputs, threads) as said:
        for _ in range(calls):
            call()
    return said


@pytest.fixture
def prepared(tmp_path):
    def prepare(model, threads):
        engine = prepare_runtime(COMPILE, model, tmp_path, threads=threads)
        engine.inputs = model.example_inputs
        return engine

    return prepare


def test_thread_counts_compile_apart_and_never_recompile(prepared):
    engine = prepared(TinyModel(), (1, 2))
    assert set(engine.regions) == {1, 2}
    assert engine.regions[1].module is not engine.regions[2].module
    for threads in (1, 2, 1, 2):  # one module switched between counts would recompile here
        said = _timed(engine, 7, threads)
        assert said == {"fell_back": False, "recompiles": 0}
    account = engine.account()
    assert account["skipped_at"] is None
    for region in account["regions"].values():
        counts = region["counts"]
        assert counts["graphs"] >= 1 and counts["failed_frames"] == 0
        assert counts["limit_hits"] == 0 and region["limit_hit_at"] is None


def test_an_untraceable_call_is_a_fallback_at_every_thread_count(prepared, capsys):
    engine = prepared(TinyLstm(), (1, 2))
    assert engine.skipped_at is not None  # while preparing: every cell after it is eager
    assert engine.fell_back(1) and engine.fell_back(2)
    assert _timed(engine, 5, 2)["fell_back"] is True
    counts = engine.account()["regions"]["1"]["counts"]
    assert counts["failed_frames"] >= 1 and counts["limit_hits"] == 0
    assert any("LSTM" in reason for reason in counts["reasons"])
    assert "torch._dynamo" not in capsys.readouterr().err


def test_the_recompile_limit_is_a_fallback_from_that_shape_on(prepared, capsys):
    """With a limit of 1, the one-agent shape (a graph of its own: sizes 1 are specialised)
    cannot compile once the export's shape has: that frame runs in eager from then on."""
    with torch._dynamo.config.patch(recompile_limit=1):
        engine = prepared(TinyModel(), (1,))
        said = _timed(engine, 1, 1)
    region = engine.regions[1]
    assert region.limit_hit_at is not None and region.limit_hit_at.startswith("1 threads: 1x1x")
    assert engine.skipped_at is None and engine.fell_back(1)
    assert region.counts.limit_hits >= 1
    assert any("recompile_limit" in line for line in region.logs)  # kept in the details
    assert any("recompile_limit" in w for w in engine.warnings())  # whole, for compile.log
    assert "recompile_limit" not in capsys.readouterr().err  # not printed
    assert said["fell_back"] is True
