"""Checkpoints of the torch models: round trips at both tasks, the task each records, the shipped
weights per task (`checkpoints/<task>/<name>.pt`), and every bad file as a one-line error."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2, Task, parse_task
from mpbench.models.base import CHECKPOINT_DIR, RandomWeightsWarning, shipped_checkpoint
from mpbench.models.registry import create_model
from tests.models.helpers import EACH_TASK, SHIPPED, TORCH, fresh, maps_for


@EACH_TASK
@pytest.mark.parametrize("name", TORCH)
def test_checkpoint_round_trip(name, task, scenes_of, maps, tmp_path):
    trained = fresh(name, task, seed=1)
    path = trained.save_checkpoint(tmp_path / "m.pt", {"epoch": 3})
    ckpt = torch.load(path, weights_only=True)
    assert ckpt["model"] == name and ckpt["config"] == trained.config and ckpt["epoch"] == 3
    assert ckpt["config"]["task"] == task.to_json()
    again = create_model(name, task=task, checkpoint=path)
    assert again.config == trained.config and again.task == task
    for k, v in trained.state_dict().items():
        assert torch.equal(v, again.state_dict()[k]), k
    other = fresh(name, task)  # seed 0: other weights
    assert other.load_checkpoint(path) == {"epoch": 3}
    scenes = scenes_of(task)[:4]
    a = trained.predict(scenes, maps_for(name, maps))
    b = other.predict(scenes, maps_for(name, maps))
    np.testing.assert_array_equal(a.trajectories, b.trajectories)
    width = next(k for k in ("hidden", "dim", "kernel", "points") if k in trained.config)
    with pytest.raises(MpbenchError, match=rf"m\.pt: options contradict .*{width}="):
        create_model(name, task=task, checkpoint=path, **{width: 8})
    assert create_model(name, task=task, checkpoint=path, seed=7).config["seed"] == 7


@pytest.mark.parametrize("name", TORCH)
def test_a_checkpoint_of_another_task_is_a_one_line_error(name, tmp_path):
    path = fresh(name, AV1).save_checkpoint(tmp_path / "av1.pt")
    want = r"av1\.pt: a checkpoint for task av1 \(20 -> 30 steps\), not av2 \(50 -> 60\)$"
    with pytest.raises(MpbenchError, match=want) as e:
        create_model(name, task=AV2, checkpoint=path)
    assert "\n" not in str(e.value)
    with pytest.raises(MpbenchError, match=want):
        fresh(name, AV2).load_checkpoint(path)
    # a task of the same shape under another name (other scoring rules) takes the weights
    same_shape = Task("av1-ade", 20, 30, best_mode="ade")
    model = create_model(name, task=same_shape, checkpoint=path)
    assert model.task == same_shape and model.config["task"]["name"] == "av1-ade"
    with pytest.raises(MpbenchError, match=r"task av1 \(20 -> 30 steps\), not obs20-h40"):
        create_model(name, task=parse_task("obs=20,horizon=40"), checkpoint=path)


def test_a_checkpoint_without_a_task_is_argoverse_1s(tmp_path):
    """Checkpoints written before tasks existed hold no task: they were Argoverse 1's."""
    path = fresh("set_transformer").save_checkpoint(tmp_path / "old.pt")
    ckpt = torch.load(path, weights_only=True)
    del ckpt["config"]["task"]
    torch.save(ckpt, path)
    model = create_model("set_transformer", task=AV1, checkpoint=path)
    assert model.task == AV1
    with pytest.raises(MpbenchError, match=r"old\.pt: a checkpoint for task av1 \(20 -> 30"):
        create_model("set_transformer", task=AV2, checkpoint=path)
    ckpt["config"]["task"] = {"name": "x", "t_obs": 0, "horizon": 5}
    torch.save(ckpt, path)
    with pytest.raises(MpbenchError, match=r"old\.pt: its config's task is not a task"):
        create_model("set_transformer", checkpoint=path)


def test_checkpoint_of_another_model_or_config(tmp_path):
    path = fresh("lstm_mhsa").save_checkpoint(tmp_path / "lstm.pt")
    with pytest.raises(MpbenchError, match=r"lstm\.pt: a checkpoint of model 'lstm_mhsa', not "):
        fresh("set_transformer").load_checkpoint(path)
    with pytest.raises(MpbenchError, match=r"lstm\.pt: a checkpoint of model 'lstm_mhsa'"):
        create_model("set_transformer", checkpoint=path)
    with pytest.raises(MpbenchError, match=r"lstm\.pt: checkpoint config differs.*hidden=32"):
        fresh("lstm_mhsa", hidden=16).load_checkpoint(path)
    # a config that rebuilds the model but weights that do not fit it
    ckpt = torch.load(path, weights_only=True)
    ckpt["state_dict"].pop("out.bias")
    torch.save(ckpt, tmp_path / "short.pt")
    with pytest.raises(MpbenchError, match=r"short\.pt: the weights do not fit lstm_mhsa"):
        create_model("lstm_mhsa", checkpoint=tmp_path / "short.pt")


def test_corrupt_or_missing_checkpoint(tmp_path):
    path = fresh("set_transformer").save_checkpoint(tmp_path / "st.pt")
    cut = tmp_path / "cut.pt"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint at all")
    torch.save({"weights": 1}, tmp_path / "other.pt")
    cases = [
        (cut, r"cut\.pt: not a readable checkpoint"),
        (tmp_path / "junk.pt", r"junk\.pt: not a readable checkpoint"),
        (tmp_path / "other.pt", r"other\.pt: not an mpbench checkpoint"),
        (tmp_path / "none.pt", r"none\.pt: no such checkpoint file"),
    ]
    for bad, match in cases:
        with pytest.raises(MpbenchError, match=match) as e:
            create_model("set_transformer", checkpoint=bad)
        assert "\n" not in str(e.value)
        with pytest.raises(MpbenchError, match=match):
            fresh("set_transformer").load_checkpoint(bad)


def test_shipped_weights_live_in_one_folder_per_task():
    assert shipped_checkpoint("vectornet", AV1) == CHECKPOINT_DIR / "av1" / "vectornet.pt"
    assert shipped_checkpoint("vectornet", AV2) == CHECKPOINT_DIR / "av2" / "vectornet.pt"
    renamed = Task("mine", 50, 60, best_mode="ade")  # Argoverse 2's shape: its weights
    assert shipped_checkpoint("vectornet", renamed) == CHECKPOINT_DIR / "av2" / "vectornet.pt"
    other = parse_task("obs=30,horizon=40")
    assert shipped_checkpoint("vectornet", other) == CHECKPOINT_DIR / other.name / "vectornet.pt"
    assert not list(CHECKPOINT_DIR.glob("*.pt")), "checkpoints belong in a task's folder"
    for folder in CHECKPOINT_DIR.iterdir():
        if folder.is_dir():
            assert folder.name in ("av1", "av2"), folder


@pytest.mark.parametrize("task", [AV1, AV2], ids=["av1", "av2"])
@pytest.mark.parametrize("name", SHIPPED)
def test_the_shipped_weights_load_and_record_their_task(name, task, recwarn):
    path = CHECKPOINT_DIR / task.name / f"{name}.pt"
    ckpt = torch.load(path, weights_only=True)
    assert ckpt["config"]["task"] == task.to_json() and ckpt["task"] == task.to_json()
    assert ckpt["selected_on"] == "val"
    side = json.loads(path.with_suffix(".json").read_text())
    assert side["config"] == ckpt["config"] and side["selected_on"] == "val"
    assert side["task"] == task.to_json() and side["data"].startswith("synthetic")
    model = create_model(name, task=task)  # pretrained
    assert not [w for w in recwarn if issubclass(w.category, RandomWeightsWarning)]
    assert model.task == task and model.weights["source"] == "shipped"
    assert model.weights["selected_on"] == "val" and model.weights["task"] == task.name
    for k, v in ckpt["state_dict"].items():
        assert torch.equal(model.state_dict()[k], v), k


def test_a_task_without_shipped_weights_gets_seeded_random_ones():
    task = parse_task("obs=30,horizon=40")
    assert not shipped_checkpoint("lstm_mhsa", task).exists()
    with pytest.warns(
        RandomWeightsWarning, match=f"lstm_mhsa: no trained weights for task {task.name}"
    ):
        a = create_model("lstm_mhsa", task=task)
    b, c = fresh("lstm_mhsa", task), fresh("lstm_mhsa", task, seed=1)
    assert all(torch.equal(v, b.state_dict()[k]) for k, v in a.state_dict().items())
    assert not torch.equal(a.state_dict()["out.weight"], c.state_dict()["out.weight"])
    assert a.task == task and a.weights == {"source": "random", "task": task.name}
