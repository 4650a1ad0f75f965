"""The Set Transformer ranking ablation's rows (the benchmark itself trains on the AV1 sample, by
hand): each variant's command parses as `mpbench train` and builds its model, so that no row fails
minutes into a run; the table reads a checkpoint's sidecar."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from mpbench.bench.st_ranking_ablation import VARIANTS, command, figures, table
from mpbench.cli import build_parser
from mpbench.cli.train import _model_args, _settings
from mpbench.models.registry import create_model


@pytest.mark.parametrize("variant", VARIANTS, ids=lambda v: v.name)
def test_each_variant_is_a_train_command_that_builds_its_model(variant, tmp_path):
    argv = command("set_transformer_goals", variant, 1, tmp_path)
    args = build_parser().parse_args(argv[1:])
    settings = _settings(args)
    assert settings.seed == 1 and settings.num_threads == 1
    model_args = _model_args(args.model_arg)
    model = create_model(args.model, pretrained=False, **model_args)
    assert all(model.config[k] == v for k, v in model_args.items())


def test_variant_names_are_unique():
    names = [v.name for v in VARIANTS]
    assert len(names) == len(set(names))


def test_a_row_is_the_kept_epochs_val_figures(tmp_path):
    val = {"mode_top1": 0.4, "k1": {"FDE": 6.0}, "k6": {"minFDE": 2.8}}
    rows = [{"train_seconds": 50.0, "val_seconds": 10.0}] * 3
    sidecar = tmp_path / "seed0.json"
    sidecar.write_text(json.dumps({"val": val, "epoch": 2, "history": rows, "stopped": "early"}))
    f = figures(sidecar)
    assert (f["top1"], f["fde1"], f["minfde6"], f["epochs"], f["kept"], f["minutes"]) == (
        0.4, 6.0, 2.8, 3, 2, 3.0,
    )  # fmt: skip
    line = table([{"model": "m", "variant": VARIANTS[0].name, "seed": 0, "figures": f}],
                 {v.name: v for v in VARIANTS})  # fmt: skip
    assert "| 0.40 " in line and "| 6.00 " in line and "3 (2)" in line


def test_collect_trains_nothing_and_tables_the_sidecars_work_holds(tmp_path):
    from mpbench.bench.st_ranking_ablation import main

    work, out = tmp_path / "work", tmp_path / "out"
    val = {"mode_top1": 0.5, "k1": {"FDE": 5.0}, "k6": {"minFDE": 2.5}}
    rows = [{"train_seconds": 30.0, "val_seconds": 30.0}]
    (work / "set_transformer" / "base").mkdir(parents=True)
    (work / "set_transformer" / "base" / "seed0.json").write_text(
        json.dumps({"val": val, "epoch": 1, "history": rows, "stopped": "early"})
    )
    args = ["--out", str(out), "--work", str(work), "--collect", "--variants", "base,no_turns"]
    assert main(args) == 0
    recorded = json.loads((out / "ablation.json").read_text())["rows"]
    assert [(r["variant"], r["seed"]) for r in recorded] == [("base", 0)]
    assert "--model-arg scorer=linear" in recorded[0]["command"]  # the rows' base, spelled out
    assert "| 0.50 " in (out / "ablation.md").read_text()


def test_a_killed_training_goes_on_with_resume_and_an_ended_one_is_read(tmp_path, monkeypatch):
    from mpbench.bench import st_ranking_ablation as ab

    calls = []
    sidecar = tmp_path / "set_transformer" / "base" / "seed0.json"
    val = {"mode_top1": 0.5, "k1": {"FDE": 5.0}, "k6": {"minFDE": 2.5}}
    rows = [{"train_seconds": 30.0, "val_seconds": 30.0}]

    def train(argv, check):  # stands in for `mpbench train`: the run ends
        calls.append(argv)
        sidecar.write_text(json.dumps({"val": val, "epoch": 1, "history": rows, "stopped": "x"}))

    monkeypatch.setattr(ab, "subprocess", SimpleNamespace(run=train))
    sidecar.parent.mkdir(parents=True)
    sidecar.write_text(json.dumps({"val": val, "epoch": 1, "history": rows}))  # killed mid-way
    row = ab.run_one("set_transformer", ab.VARIANTS[0], 0, tmp_path)
    assert len(calls) == 1 and calls[0][-1] == "--resume" and "--resume" not in row["command"]
    ab.run_one("set_transformer", ab.VARIANTS[0], 0, tmp_path)
    assert len(calls) == 1  # ended: read, not trained again


def test_a_second_stage_starts_from_its_first_stages_checkpoint(tmp_path, monkeypatch):
    """A ranking stage's command builds its first stage's model (those options first, its own
    win) and names that stage's checkpoint as --init; the first stage is trained before it."""
    from mpbench.bench import st_ranking_ablation as ab

    stage = next(v for v in VARIANTS if v.name == "mirror_rank_stage")
    argv = command("set_transformer", stage, 2, tmp_path)
    args = build_parser().parse_args(argv[1:])
    assert args.init == tmp_path / "set_transformer" / "focal_mirror" / "seed2.pt"
    assert args.out == tmp_path / "set_transformer" / "mirror_rank_stage" / "seed2.pt"
    s = _settings(args)
    assert (s.p_rotate, s.p_mirror, s.alpha, s.beta, s.gamma) == (0.0, 0.5, 0.0, 0.0, 0.0)
    assert s.train_only == ("score_head",) and s.select_metric == "brier-minFDE"
    assert _model_args(args.model_arg)["scorer"] == "focal_query_trajectory"

    trained = []
    val = {"mode_top1": 0.5, "k1": {"FDE": 5.0}, "k6": {"minFDE": 2.5}}

    def train(argv, check):  # stands in for `mpbench train`: writes the sidecar of its --out
        out = argv[argv.index("--out") + 1]
        trained.append(out)
        info = {"val": val, "epoch": 1, "history": [{"train_seconds": 1, "val_seconds": 1}],
                "stopped": "x"}  # fmt: skip
        ab.Path(out).with_suffix(".json").write_text(json.dumps(info))

    monkeypatch.setattr(ab, "subprocess", SimpleNamespace(run=train))
    ab.run_one("set_transformer", stage, 0, tmp_path)
    assert [ab.Path(t).parent.name for t in trained] == ["focal_mirror", "mirror_rank_stage"]
