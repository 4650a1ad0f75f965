"""The plug-in through mpbench's command line, as a user runs it: listed, trained for two epochs,
checked (`mpbench check`: the contract, the ONNX export, torch.compile, the counters), every suite
run at --quick with the trained checkpoint, and `predict` then `score` giving exactly the
accuracy records `run` gave.

One training and one run serve every test (`flow`, once per module): they are the slow part."""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

import pytest

pytest.importorskip(
    "mpbench_gru", reason="the example plug-in is not installed: pip install -e examples/plugin"
)

import torch

from mpbench.cli import main
from mpbench.run.record_rows import record_dicts

MODEL = "gru_mlp"
DIST = "mpbench-gru-example"  #: the plug-in's distribution (examples/plugin/pyproject.toml)
#: The smallest synthetic set on which every suite has scenes: 32 train, 4 val, 4 test.
DATA = "synthetic:scenes=40,seed=2"
#: The runtime the latency suite times: torch eager. `mpbench check` exports to ONNX and
#: compiles the module already; timing those runtimes too would add a minute, not coverage.
RUNTIMES = ("torch-eager",)
SUITES = ("accuracy", "complexity", "latency", "latency-data")
SCORED_AS = "gru_mlp_file"  #: the name `score` records the predictions under
#: Accuracy records that are timings (seconds), which `score` has no call to time.
TIMINGS = ("fit_s", "predict_s")


@dataclass(frozen=True)
class Flow:
    """The files of one train -> run -> predict -> score of the plug-in."""

    checkpoint: Path
    check: tuple[int, str]  #: `mpbench check`'s exit status and checklist
    run: dict  #: run.json of `mpbench run`
    scored: dict  #: run.json of `mpbench score`


def mpbench(*argv: str) -> None:
    """Run `mpbench ARGV` in this process; fail the test on a non-zero exit."""
    code = main(list(argv))
    assert code == 0, f"mpbench {' '.join(argv)} exited {code}"


@pytest.fixture(scope="module")
def flow(tmp_path_factory, cache_dir) -> Flow:
    top = tmp_path_factory.mktemp("flow")
    cache = ("--cache-dir", str(cache_dir))
    checkpoint = top / "checkpoints" / f"{MODEL}.pt"
    train = ("--epochs", "2", "--batch", "8", "--out", str(checkpoint))
    mpbench("train", MODEL, "--data", DATA, *train, *cache)
    with contextlib.redirect_stdout(io.StringIO()) as checklist:
        code = main(["check", MODEL, "--checkpoint", str(checkpoint), *cache])
    check = (code, checklist.getvalue())
    runtimes = [a for r in RUNTIMES for a in ("--runtime", r)]
    run_dir, scored_dir, pred = top / "run", top / "scored", top / "pred.npz"
    mpbench(
        "run", "--model", MODEL, "--quick", "--data", DATA, "--checkpoints",
        str(checkpoint.parent), *runtimes, "--out", str(run_dir), *cache,
    )  # fmt: skip
    mpbench(
        "predict", MODEL, "--data", DATA, "--split", "test", "--checkpoint", str(checkpoint),
        "--out", str(pred), *cache,
    )  # fmt: skip
    mpbench("score", "--data", DATA, "--pred", str(pred), "--name", SCORED_AS,
            "--out", str(scored_dir), *cache)  # fmt: skip
    read = lambda d: json.loads((d / "run.json").read_text())  # noqa: E731
    return Flow(checkpoint, check, read(run_dir), read(scored_dir))


def test_listed(capsys):
    mpbench("list", MODEL)
    rows = [line for line in capsys.readouterr().out.splitlines() if f" {MODEL} " in line]
    assert len(rows) == 1, rows
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert cells[:4] == [MODEL, "user", "Traj.", "6"], cells


def test_trained_two_epochs(flow):
    sidecar = json.loads(flow.checkpoint.with_suffix(".json").read_text())
    assert sidecar["model"] == MODEL and len(sidecar["history"]) == 2
    assert sidecar["data"] == DATA and sidecar["selected_on"] == "val"
    from mpbench.models.registry import create_model

    trained = torch.load(flow.checkpoint, weights_only=True)["state_dict"]
    fresh = create_model(MODEL, pretrained=False).state_dict()
    assert any(not torch.equal(trained[k], fresh[k]) for k in fresh), "training changed nothing"


def test_check_passes(flow):
    code, checklist = flow.check
    assert code == 0, checklist
    passed = [line[2:] for line in checklist.splitlines() if line.startswith("✓ ")]
    for name in ("predict", "batch-first inputs", "ONNX export", "torch.compile"):
        assert any(line.startswith(name) for line in passed), (name, checklist)


def test_every_suite_ran_with_the_checkpoint(flow):
    assert not flow.run["errors"], flow.run["errors"]
    weights = flow.run["models"][MODEL]["weights"]
    assert weights["source"] == "checkpoint" and weights["epoch"] == 2, weights
    assert Path(weights["path"]).parts[-2:] == flow.checkpoint.parts[-2:], weights
    code = flow.run["models"][MODEL]["provenance"]  # the plug-in's distribution and version
    assert (code["distribution"], code["version"]) == (DIST, metadata.version(DIST)), code
    ours = [r for r in record_dicts(flow.run) if r["model"] == MODEL]
    assert {r["kind"] for r in ours} >= set(SUITES)
    timed = {r.get("runtime") for r in ours if r["kind"] == "latency"}
    assert timed >= set(RUNTIMES), timed


def accuracy(records: list[dict], model: str) -> dict:
    """{(metric, k, split, n, min_criterion): value} of `model`'s accuracy records."""
    keys = ("metric", "k", "split", "n", "min_criterion")
    return {
        tuple(r[k] for k in keys): r["value"]
        for r in records
        if r["model"] == model and r["kind"] == "accuracy" and r["metric"] not in TIMINGS
    }


def test_predict_then_score_is_run(flow):
    ran = accuracy(record_dicts(flow.run), MODEL)
    scored = accuracy(record_dicts(flow.scored), SCORED_AS)
    assert {k[1] for k in ran} >= {1, 6} and ran
    assert scored == ran  # exactly: the same predictions, the same metrics
