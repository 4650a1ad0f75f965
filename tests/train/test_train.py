"""`mpbench train`: the loss on hand cases, determinism, checkpoints, the task (Argoverse 1's and
2's) and selection on val only (the augmentations: test_augment.py; data-parallel training:
tests/train).

The loop is exercised with a small stand-in model (`tests.train.standin`, registered for this
module's tests only) and with every torch model of the registry, for one step each at both
tasks. Argoverse 2-sized training runs on scenes built in the test (`built_data`) in place of a
source.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import torch

from mpbench.cli import main
from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2, Task
from mpbench.data.bulk import LoadOptions
from mpbench.models.registry import create_model
from mpbench.train import TrainSettings, checkpoint_info, read_checkpoint, train
from mpbench.train.data import check_collation, collate
from mpbench.train.loss import loss
from tests.models.helpers import EACH_TASK, task_scene
from tests.scenes import make_scene
from tests.train.standin import (  # noqa: F401 (fixtures)
    DATA,
    OtherStandIn,
    StandIn,
    cache_fixture,
    registered,
    train_standin,
)

ROOT = Path(__file__).resolve().parents[2]
T = AV1.horizon


def _modes(*offsets, t=T):
    """Target along +x; one mode per offset (metres, +y), constant."""
    target = torch.stack([torch.linspace(1, 30, t), torch.zeros(t)], -1)[None]
    trajs = torch.stack([target[0] + torch.tensor([0.0, o]) for o in offsets])[None]
    return trajs, target


# --- loss -------------------------------------------------------------------------------------
def test_a_perfect_single_mode_scores_zero_errors_and_t_log_2pi():
    trajs, target = _modes(0.0)
    total, parts = loss(trajs, torch.zeros(1, 1), target)
    assert parts["ade"] == 0 and parts["fde"] == 0
    assert parts["nll"] == pytest.approx(T * math.log(2 * math.pi), rel=1e-6)
    assert float(total) == pytest.approx(0.75 * T * math.log(2 * math.pi), rel=1e-6)


def test_nll_is_the_mixture_log_likelihood():
    trajs, target = _modes(0.0, 1.0, 2.0)
    logits = torch.tensor([[0.3, -1.0, 2.0]])
    _, parts = loss(trajs, logits, target)
    log_pi = torch.log_softmax(logits, -1)[0].double()
    sq = torch.tensor([0.0, 1.0, 4.0], dtype=torch.float64) * T
    want = -torch.logsumexp(log_pi - 0.5 * sq, 0) + T * math.log(2 * math.pi)
    assert parts["nll"] == pytest.approx(float(want), rel=1e-6)


def test_winner_takes_all_on_the_mode_of_least_fde():
    trajs, target = _modes(3.0, -1.0, 2.0)
    trajs = trajs.clone().requires_grad_(True)
    s = TrainSettings(alpha=0.0, delta=0.0)
    total, parts = loss(trajs, torch.zeros(1, 3), target, s)
    assert parts["ade"] == pytest.approx(1.0) and parts["fde"] == pytest.approx(1.0)
    assert float(total.detach()) == pytest.approx(1.0 + 0.5)
    total.backward()
    moved = trajs.grad.abs().sum(dim=(0, 2, 3))
    assert moved[1] > 0 and moved[0] == 0 and moved[2] == 0  # only the winner learns
    # a mode better on average but worse at the end loses to the one best at the end
    a = target.clone()
    a[0, :-1, 1] += 0.1
    a[0, -1, 1] += 5.0
    b = target + torch.tensor([0.0, 1.0])
    _, parts = loss(torch.stack([a[0], b[0]])[None], torch.zeros(1, 2), target, s)
    assert parts["fde"] == pytest.approx(1.0) and parts["ade"] == pytest.approx(1.0)


def test_the_ranking_term_is_the_cross_entropy_on_the_least_fde_mode():
    trajs, target = _modes(3.0, -1.0, 2.0)  # mode 1 ends nearest
    logits = torch.tensor([[2.0, 0.0, 1.0]], requires_grad=True)
    plain = TrainSettings(delta=0.0)
    ranked = TrainSettings(delta=2.0)
    base, _ = loss(trajs, logits, target, plain)
    total, parts = loss(trajs, logits, target, ranked)
    ce = -torch.log_softmax(logits, -1)[0, 1]
    assert parts["ce"] == pytest.approx(float(ce))
    assert float(total - base) == pytest.approx(2.0 * float(ce), rel=1e-6)
    total.backward()
    assert logits.grad[0, 1] < 0 < logits.grad[0, 0]  # the winner's probability is pushed up


def test_loss_is_stable_far_off():
    trajs, target = _modes(1000.0, 2000.0)
    trajs = trajs.clone().requires_grad_(True)
    logits = torch.tensor([[50.0, -50.0]], requires_grad=True)
    total, parts = loss(trajs, logits, target)
    want = 0.5 * T * 1000.0**2 - float(torch.log_softmax(logits.detach(), -1)[0, 0])
    assert parts["nll"] == pytest.approx(want + T * math.log(2 * math.pi), rel=1e-5)
    total.backward()
    assert torch.isfinite(trajs.grad).all() and torch.isfinite(logits.grad).all()


# --- data and loop ----------------------------------------------------------------------------
def test_collate_pads_with_zeros_and_matches_batch_encoding():
    scenes = [make_scene(n, seed=n, scene_id=f"s{n}") for n in (2, 6, 4)]
    check_collation(StandIn(), scenes, None)
    a = torch.ones(1, 2, 3)
    b = torch.ones(1, 4, 3)
    (c,) = collate([(a,), (b,)])
    assert c.shape == (2, 4, 3) and c[0, 2:].eq(0).all() and c[1].eq(1).all()


def test_training_is_deterministic_and_checkpoints_round_trip(tmp_path, cache):
    a = train_standin(tmp_path / "a.pt", cache, max_scenes=48)
    b = train_standin(tmp_path / "b.pt", cache, max_scenes=48)
    sa = read_checkpoint(tmp_path / "a.pt")["state_dict"]
    sb = read_checkpoint(tmp_path / "b.pt")["state_dict"]
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert a["history"] == [{**r, "train_seconds": a["history"][0]["train_seconds"],
                             "val_seconds": a["history"][0]["val_seconds"]}
                            for r in b["history"]]  # fmt: skip
    assert a["val"]["select"] == "minFDE@6" and a["train_scenes"] == 48

    model = StandIn()
    assert not all(torch.equal(model.state_dict()[k], sa[k]) for k in sa)
    extra = model.load_checkpoint(tmp_path / "a.pt")
    assert all(torch.equal(model.state_dict()[k], sa[k]) for k in sa)
    for key in ("data", "data_hash", "val", "epoch", "settings", "mpbench_version",
                "torch_version", "history"):  # fmt: skip
        assert key in extra, key
    assert extra["data"] == DATA and extra["settings"]["batch"] == 16
    side = json.loads((tmp_path / "a.json").read_text())
    assert "state_dict" not in side and side["val"] == extra["val"]
    info = checkpoint_info(tmp_path / "a.pt")
    assert info["parameters"] == model.n_parameters() and info["warnings"] == []
    assert checkpoint_info(tmp_path / "a.pt", data_hash="other")["warnings"]

    with pytest.raises(MpbenchError, match="hidden"):
        StandIn(hidden=8).load_checkpoint(tmp_path / "a.pt")
    with pytest.raises(MpbenchError, match=r"standin_train.*standin_other"):
        OtherStandIn().load_checkpoint(tmp_path / "a.pt")


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty", "not a checkpoint"])
def test_a_corrupt_checkpoint_is_a_clear_error(tmp_path, damage):
    path = tmp_path / "m.pt"
    model = StandIn()
    model.save_checkpoint(path, {"epoch": 1})
    raw = path.read_bytes()
    if damage == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "garbage":
        path.write_bytes(b"not a torch file at all" * 10)
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        torch.save([1, 2, 3], path)
    for load in (read_checkpoint, checkpoint_info, model.load_checkpoint):
        with pytest.raises(MpbenchError, match=re.escape(str(path))):
            load(path)


def test_cli_trains_and_refuses_a_model_that_does_not_learn(tmp_path, cache, capsys):
    out = tmp_path / "c.pt"
    args = ["train", "standin_train", "--data", DATA, "--out", str(out), "--epochs", "1",
            "--batch", "32", "--max-scenes", "32", "--cache-dir", str(cache)]  # fmt: skip
    assert main(args) == 0
    assert "val minFDE@6" in capsys.readouterr().out and out.exists()
    assert main([*args[:1], "constant_velocity", *args[2:]]) == 2
    assert "not a torch model" in capsys.readouterr().err


def _torch_models() -> list[str]:
    from mpbench.models.registry import cost_only, list_models, model_info

    return [
        n
        for n in list_models()
        if model_info(n).module.startswith(("mpbench.models", "baselines.vectornet"))
        and not cost_only(n)
        and not model_info(n).joint
    ]  # fmt: skip  (reference: untrained; joint: tests/baselines/test_vectornet_joint.py)


@EACH_TASK
@pytest.mark.parametrize("name", _torch_models())
def test_every_torch_model_of_the_registry_trains(name, task, tmp_path, cache, monkeypatch):
    """At Argoverse 1's task on the synthetic source, at Argoverse 2's on scenes built here."""
    if task != AV1:
        built_data(monkeypatch, task, n_train=16)
    s = TrainSettings(epochs=1, batch=16, max_scenes=16, max_val_scenes=8)
    out = tmp_path / f"{name}.pt"
    info = train(name, DATA, "auto", out, s, load_options=LoadOptions(cache_dir=cache),
                 progress=False, task=task)  # fmt: skip
    assert math.isfinite(info["history"][0]["train"]["loss"])
    assert info["augment"] != "off"  # every model gets the paper's augmentations
    turns = "quarter_turns=False" not in info["augment"]  # but a model may refuse the turns
    assert info["settings"]["p_rotate"] == (s.p_rotate if turns else 0.0)
    assert info["task"] == task.to_json()
    model = create_model(name, task=task, checkpoint=out)
    saved = read_checkpoint(out)["state_dict"]
    assert all(torch.equal(v, saved[k]) for k, v in model.state_dict().items())


# --- the task and what selects ---------------------------------------------------------------
def built_data(monkeypatch, length: Task, n_train: int = 24, n_val: int = 8) -> list:
    """Serve `mpbench train` scenes of `length`'s size built here (no map) in place of any
    source's train and val splits; returns the (split, task) of every load asked for."""
    from mpbench.data import evalset

    made = {}
    for k, (split, n) in enumerate((("train", n_train), ("val", n_val))):
        made[split] = [
            task_scene(length, 2 + i % 5, seed=i + 100 * k, scene_id=f"{split}{i}")
            for i in range(n)
        ]
    asked = []

    def load(data, split, options=None, task=None, need_future=True):
        task = task if task is not None else getattr(options, "task", None)
        asked.append((split, task))
        return evalset.EvalSet(data, split, made[split], f"built-{split}", Counter(), set(), task)

    monkeypatch.setattr(evalset, "load_eval_set", load)
    return asked


def test_the_epoch_and_the_plateaus_are_chosen_on_val_and_test_is_never_loaded(
    tmp_path, cache, monkeypatch
):
    from mpbench.data import sources

    splits, steps = [], []
    real_load = sources.load_source
    real_step = torch.optim.lr_scheduler.ReduceLROnPlateau.step

    def load(spec, split, options=None):
        splits.append(split)
        return real_load(spec, split, options)

    def step(self, metric, *a, **kw):
        steps.append(float(metric))
        return real_step(self, metric, *a, **kw)

    monkeypatch.setattr(sources, "load_source", load)
    monkeypatch.setattr(torch.optim.lr_scheduler.ReduceLROnPlateau, "step", step)
    info = train_standin(tmp_path / "m.pt", cache, epochs=3, max_scenes=32, plateau_patience=0)
    assert sorted(set(splits)) == ["train", "val"]
    vals = [r["val"]["value"] for r in info["history"]]
    assert steps == vals  # the schedule sees the val metric and nothing else
    assert info["epoch"] == 1 + int(np.argmin(vals)) and info["val"]["value"] == min(vals)
    side = json.loads((tmp_path / "m.json").read_text())
    assert side["selected_on"] == "val" and side["task"] == AV1.to_json()
    assert side["config"]["task"] == AV1.to_json() and side["epoch"] == info["epoch"]
    assert read_checkpoint(tmp_path / "m.pt")["selected_on"] == "val"


def test_training_for_argoverse_2s_task(tmp_path, monkeypatch):
    """60-step targets from scenes of 50 observed and 60 future steps; the checkpoint is one of
    av2 and loads only for it."""
    asked = built_data(monkeypatch, AV2)
    s = TrainSettings(epochs=2, batch=8)
    info = train("standin_train", DATA, "auto", tmp_path / "av2.pt", s, task="av2", progress=False)
    assert asked == [("train", AV2), ("val", AV2)]  # loaded for the task asked
    assert info["task"] == AV2.to_json() and info["config"]["task"] == AV2.to_json()
    model = create_model("standin_train", task=AV2, checkpoint=tmp_path / "av2.pt")
    assert model.task == AV2 and model.predict([task_scene(AV2)]).trajectories.shape[2] == 60
    with pytest.raises(MpbenchError, match=r"a checkpoint for task av2 \(50 -> 60 steps\), not"):
        create_model("standin_train", task=AV1, checkpoint=tmp_path / "av2.pt")


def test_the_task_defaults_to_the_sources_own(tmp_path, monkeypatch):
    asked = built_data(monkeypatch, AV2)
    s = TrainSettings(epochs=1, batch=8)
    info = train("standin_train", "av2:/no/such/folder", "none", tmp_path / "m.pt", s,
                 progress=False)  # fmt: skip
    assert asked[0] == ("train", AV2) and info["task"]["name"] == "av2"
    opts = LoadOptions(task=AV2)  # the task of the load options when none is given
    info = train("standin_train", DATA, "none", tmp_path / "n.pt", s, load_options=opts,
                 progress=False)  # fmt: skip
    assert info["task"]["name"] == "av2"


def test_data_shorter_than_the_horizon_is_a_one_line_error(tmp_path):
    from tests.data.av1_files import av1_csv, write_files

    write_files(tmp_path / "av1", {f"data/{i}.csv": av1_csv(seed=i) for i in range(12)})
    data = f"av1:{tmp_path / 'av1'}"  # Argoverse 1: 20 observed and 30 future steps
    s = TrainSettings(epochs=1, batch=8)
    opts = LoadOptions(cache_dir=tmp_path / "cache", progress=False)
    want = r"no scene with 50 observed and 60 fully observed future steps for the av2 task"
    with pytest.raises(MpbenchError, match=want + r".*fewer than 50 observed steps") as e:
        train("standin_train", data, "none", tmp_path / "m.pt", s, task=AV2, progress=False,
              load_options=opts)  # fmt: skip
    assert "\n" not in str(e.value) and str(e.value).startswith(f"--data {data}: ")
    assert not (tmp_path / "m.pt").exists()


def test_cli_takes_the_task(tmp_path, cache, monkeypatch, capsys):
    args = ["train", "standin_train", "--data", DATA, "--out", str(tmp_path / "c.pt"),
            "--epochs", "1", "--batch", "8", "--cache-dir", str(cache)]  # fmt: skip
    assert main([*args, "--task", "obs=0,horizon=5"]) == 2
    err = capsys.readouterr().err
    assert "--task 'obs=0,horizon=5': obs must be at least 2" in err and len(err.splitlines()) == 1
    built_data(monkeypatch, AV2)
    assert main([*args, "--task", "av2"]) == 0
    assert "task av2" in capsys.readouterr().out
    assert read_checkpoint(tmp_path / "c.pt")["task"]["name"] == "av2"


def test_the_default_checkpoints_script_takes_a_task_and_refuses_others():
    script = ROOT / "scripts" / "train_default_checkpoints.sh"
    run = subprocess.run(["bash", str(script)], env={**os.environ, "TASK": "av3"},
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert run.returncode == 2 and "TASK must be av1, av2 or av2-multi, not 'av3'" in run.stderr
    assert 'SHIPPED="mpbench/models/checkpoints/$TASK"' in script.read_text()


def test_the_default_checkpoints_script_trains_the_joint_models_at_the_joint_task(tmp_path):
    """TASK=av2-multi lists the joint models (its check: every joint torch model listed) and
    ships them beside av2's weights."""
    script = ROOT / "scripts" / "train_default_checkpoints.sh"
    env = {**os.environ, "MPBENCH": "echo", "PYTHON": sys.executable, "PYTHONPATH": str(ROOT),
           "TASK": "av2-multi"}  # fmt: skip
    run = subprocess.run(["bash", str(script)], env=env, capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    (line,) = run.stdout.splitlines()
    assert line.startswith("train vectornet_joint --data synthetic --task av2-multi --map auto")
    assert "--out mpbench/models/checkpoints/av2/vectornet_joint.pt" in line


def test_the_default_checkpoints_script_lists_every_trainable_torch_model(tmp_path):
    """Its check passes with today's registry (the reference architectures, random weights by
    design, are not trained) and it hands each model to mpbench train."""
    script = ROOT / "scripts" / "train_default_checkpoints.sh"
    env = {**os.environ, "MPBENCH": "echo", "PYTHON": sys.executable, "OUT": str(tmp_path),
           "PYTHONPATH": str(ROOT)}  # fmt: skip
    run = subprocess.run(["bash", str(script), "vectornet"], env=env, capture_output=True,
                         text=True, timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.startswith("train vectornet --data synthetic --task av1")
    seeds = subprocess.run(["bash", str(script), "vectornet"], env={**env, "SEEDS": "0 1"},
                           capture_output=True, text=True, timeout=300)  # fmt: skip
    assert [line.split("--out ")[1].split()[0] for line in seeds.stdout.splitlines()] == [
        str(tmp_path / "vectornet" / f"seed{s}.pt") for s in (0, 1)
    ]
    one = subprocess.run(["bash", str(script), "vectornet"], env={**env, "SEEDS": "2"},
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert f"--out {tmp_path / 'vectornet' / 'seed2.pt'} " in one.stdout  # one seed: its folder
    assert f"--out {tmp_path / 'vectornet.pt'} " in run.stdout  # SEEDS unset: the shipped layout
    with_args = {**env, "MODEL_ARGS": "scorer=endpoint dim=32"}
    args = subprocess.run(["bash", str(script), "set_transformer"], env=with_args,
                          capture_output=True, text=True)  # fmt: skip
    assert args.stdout.rstrip().endswith("--model-arg scorer=endpoint --model-arg dim=32")
    resumed = subprocess.run(["bash", str(script), "vectornet"], env={**env, "RESUME": "1"},
                             capture_output=True, text=True)  # fmt: skip
    assert resumed.stdout.rstrip().endswith("--resume") and "--resume" not in run.stdout
    real = {**env, "DATA": "av1:x.tar.xz", "OUT": str(ROOT / "mpbench/models/checkpoints/av1")}
    refused = subprocess.run(["bash", str(script)], env=real, capture_output=True, text=True)
    assert refused.returncode == 2 and "is not synthetic: give an OUT outside" in refused.stderr


def test_training_stops_patience_epochs_after_the_best_and_keeps_it(tmp_path, cache, monkeypatch):
    from mpbench.train import trainer

    script = iter([5.0, 4.0, 4.5, 4.2, 4.1, 3.0, 2.0])  # best at 2, then none better for 3
    real = trainer.evaluate

    def scripted(*a, **kw):
        out = real(*a, **kw)
        return {**out, "value": next(script)}

    monkeypatch.setattr(trainer, "evaluate", scripted)
    info = train_standin(tmp_path / "m.pt", cache, epochs=7, max_scenes=16, patience=3,
                         stop_smoothing=0.0)  # fmt: skip
    assert len(info["history"]) == 5 and info["epoch"] == 2
    assert info["stopped"] == "early: no better val minFDE@6 in 3 epochs"
    assert json.loads((tmp_path / "m.json").read_text())["stopped"] == info["stopped"]
    assert "mode_top1" in info["val"]  # the ranking of the six modes, on val
    monkeypatch.setattr(trainer, "evaluate", real)
    capped = train_standin(tmp_path / "c.pt", cache, epochs=2, max_scenes=16, patience=None)
    assert len(capped["history"]) == 2 and capped["stopped"] == "at the epoch cap (2)"


def test_patience_counts_on_the_smoothed_val_and_the_raw_best_is_kept(tmp_path, cache, monkeypatch):
    from mpbench.train import trainer

    # a lucky epoch 2, then noise around a falling trend: the raw values stop at epoch 5 (3
    # epochs after 2), the smoothed ones (weight 0.5: 5, 4.25, 4.38, 4.04, 4.02, 3.51) go on
    script = iter([5.0, 3.5, 4.5, 3.7, 4.0, 3.0])
    real = trainer.evaluate
    monkeypatch.setattr(trainer, "evaluate", lambda *a, **kw: {**real(*a, **kw),
                                                                "value": next(script)})  # fmt: skip
    info = train_standin(tmp_path / "m.pt", cache, epochs=6, max_scenes=16, patience=3,
                         stop_smoothing=0.5)  # fmt: skip
    assert len(info["history"]) == 6 and info["epoch"] == 6
    assert info["stopped"] == "at the epoch cap (6)"


def test_model_args_shape_the_model_and_are_recorded(tmp_path, cache):
    from mpbench.cli.train import _model_args

    assert _model_args(["velocity=true", "hidden=32", "name=abc"]) == {
        "velocity": True, "hidden": 32, "name": "abc",
    }  # fmt: skip
    with pytest.raises(MpbenchError, match="--model-arg 'x': give KEY=VALUE"):
        _model_args(["x"])
    settings = TrainSettings(epochs=1, batch=16, max_scenes=16, max_val_scenes=8)
    out = tmp_path / "v.pt"
    info = train("vectornet", DATA, "auto", out, settings, model_args={"velocity": False},
                 load_options=LoadOptions(cache_dir=cache), progress=False)  # fmt: skip
    assert info["config"]["velocity"] is False
    assert info["settings"]["p_rotate"] == 0.0 < settings.p_rotate  # VectorNet is never turned
    with pytest.raises(MpbenchError, match="bad option"):
        train("vectornet", DATA, "auto", out, settings, model_args={"nope": 1},
              load_options=LoadOptions(cache_dir=cache), progress=False)  # fmt: skip


def test_a_checkpoint_is_refused_on_the_scenes_it_was_trained_or_selected_on(tmp_path, cache):
    from mpbench.models.checkpoint import seen_scenes
    from mpbench.run.suites import run_accuracy

    ckpt = tmp_path / "ck" / "standin_train.pt"
    train_standin(ckpt, cache, max_scenes=16)
    seen = seen_scenes(ckpt)
    assert [len(seen["train"]), len(seen["val"])] == [16, 8]
    assert "scenes_seen" not in json.loads(ckpt.with_suffix(".json").read_text())
    opts = LoadOptions(cache_dir=cache, progress=False)
    for split, why in (("train", "train scenes"), ("val", "val scenes"), ("test", None)):
        run = run_accuracy(["standin_train"], data=DATA, split=split, checkpoints=ckpt.parent,
                           out=tmp_path / split, load_options=opts)  # fmt: skip
        errors = [e.message for e in run.errors if e.model == "standin_train"]
        if why is None:
            assert not errors and run.select()
        else:
            assert len(errors) == 1 and f"are among the {why} of its checkpoint" in errors[0]


def test_a_module_that_returns_probabilities_is_refused_before_training(tmp_path, monkeypatch):
    from mpbench.core.contract import PROBABILITIES

    monkeypatch.setattr(StandIn, "module_outputs", PROBABILITIES)
    s = TrainSettings(epochs=1, batch=8, max_scenes=8)
    with pytest.raises(MpbenchError, match=r"returns probabilities.*return logits"):
        train("standin_train", DATA, "none", tmp_path / "m.pt", s, progress=False)
    assert not (tmp_path / "m.pt").exists()
