"""`mpbench train --init CKPT --train-only PREFIX` (`mpbench.train.init`): a second stage
starts from a trained checkpoint's weights, moves only the parameters under its prefixes,
records the starting checkpoint by content, and refuses in one line what would leave weights
untrained."""

from __future__ import annotations

from dataclasses import asdict

import pytest
import torch

from mpbench.cli import build_parser
from mpbench.cli.train import _settings
from mpbench.core.errors import MpbenchError
from mpbench.data.bulk import LoadOptions
from mpbench.data.files import digest_file
from mpbench.models.registry import create_model
from mpbench.train import TrainSettings, resume, train
from mpbench.train import init as init_mod
from tests.train.standin import DATA, cache_fixture, registered, train_standin  # noqa: F401


def _stage2(out, cache, init, **kw):
    settings = TrainSettings(**{"epochs": 1, "batch": 16, "max_scenes": 16, **kw})
    return train("standin_train", DATA, "auto", out, settings, init=init,
                 load_options=LoadOptions(cache_dir=cache), progress=False)  # fmt: skip


@pytest.fixture(scope="module")
def first(tmp_path_factory, cache):
    """A trained stand-in checkpoint: the first stage."""
    out = tmp_path_factory.mktemp("first") / "a.pt"
    train_standin(out, cache, max_scenes=16, patience=None)
    return out


def _weights(path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["state_dict"]


def test_a_second_stage_moves_only_its_prefix_and_records_its_start_by_content(
    tmp_path, cache, first
):
    info = _stage2(tmp_path / "b.pt", cache, first, train_only=("head",), alpha=0.0)
    a, b = _weights(first), _weights(tmp_path / "b.pt")
    assert a.keys() == b.keys()
    for name in a:
        assert torch.equal(a[name], b[name]) == (not name.startswith("head.")), name
    assert info["init"] == digest_file(first) and info["init_from"] == str(first)
    assert info["init_epoch"] == torch.load(first, weights_only=True)["epoch"]
    assert list(info["settings"]["train_only"]) == ["head"]


def test_init_alone_starts_every_weight_from_the_checkpoint(first):
    model = create_model("standin_train", pretrained=False, seed=7)
    fresh = {k: v.clone() for k, v in model.module.state_dict().items()}
    init_mod.start_from(model.module, "standin_train", model.task, first, ())
    assert all(torch.equal(model.module.state_dict()[k], v) for k, v in _weights(first).items())
    assert not all(torch.equal(fresh[k], v) for k, v in _weights(first).items())


def _damaged(tmp_path, first, drop: str):
    """`first` without the weight `drop`: a checkpoint of another configuration of a head."""
    ckpt = torch.load(first, weights_only=True)
    del ckpt["state_dict"][drop]
    path = tmp_path / "other.pt"
    torch.save(ckpt, path)
    return path


def test_a_weight_missing_there_starts_fresh_only_under_train_only(tmp_path, first):
    other = _damaged(tmp_path, first, "head.weight")
    model = create_model("standin_train", pretrained=False)
    fresh = model.module.head.weight.detach().clone()
    with pytest.raises(MpbenchError, match=r"head\.weight is absent there .* not under --train"):
        init_mod.start_from(model.module, "standin_train", model.task, other, ())
    init_mod.start_from(model.module, "standin_train", model.task, other, ("head",))
    assert torch.equal(model.module.head.weight, fresh)  # its own initialisation
    assert torch.equal(model.module.enc.weight, _weights(first)["enc.weight"])


def test_freezing_leaves_only_the_prefix_to_the_optimiser():
    module = create_model("standin_train", pretrained=False).module
    n = init_mod.freeze_outside(module, ("head",))
    assert n == sum(p.numel() for p in module.head.parameters())
    assert [name for name, p in module.named_parameters() if p.requires_grad] == [
        "head.weight",
        "head.bias",
    ]
    fresh = create_model("standin_train", pretrained=False).module
    fresh.goal.weight.requires_grad_(False)  # frozen by the model itself: stays so
    assert init_mod.freeze_outside(fresh, ()) == sum(
        p.numel() for n, p in fresh.named_parameters() if n != "goal.weight"
    )
    assert not fresh.goal.weight.requires_grad


@pytest.mark.parametrize(
    "kw, init, match",
    [
        ({"train_only": ("head",)}, None, "--train-only needs --init"),
        ({"train_only": ("heads",)}, "first", "--train-only heads: model 'standin_train' has no"),
        ({}, "missing", r"--init: checkpoint .*nope\.pt: no such file"),
        ({}, "same", "the same file as --out"),
    ],
)
def test_what_would_leave_weights_untrained_is_one_line(tmp_path, cache, first, kw, init, match):
    out = first if init == "same" else tmp_path / "b.pt"
    path = {"first": first, "same": first, "missing": tmp_path / "nope.pt", None: None}[init]
    with pytest.raises(MpbenchError, match=match):
        _stage2(out, cache, path, **kw)


def test_a_checkpoint_of_another_model_or_task_is_refused(first):
    model = create_model("set_transformer", pretrained=False)
    with pytest.raises(MpbenchError, match="a checkpoint of model 'standin_train', not 'set_tr"):
        init_mod.start_from(model.module, "set_transformer", model.task, first, ())
    av2 = create_model("standin_train", pretrained=False, task="av2")
    with pytest.raises(MpbenchError, match="trained for task 'av1', this run is for 'av2'"):
        init_mod.start_from(av2.module, "standin_train", av2.task, first, ())


def test_a_resume_state_of_another_start_is_refused(tmp_path):
    meta = {"settings": asdict(TrainSettings()), "init": "aaa"}
    state = resume.LoopState(1, {}, {}, {}, [], None, None)
    path = tmp_path / "s.resume.pt"
    resume.save(path, state, resume.identity("m", {}, meta))
    with pytest.raises(MpbenchError, match="it differs in init"):
        resume.load(path, resume.identity("m", {}, {**meta, "init": "bbb"}))
    plain = {"settings": asdict(TrainSettings())}  # no --init, as before the option existed
    resume.save(path, state, resume.identity("m", {}, plain))
    assert resume.load(path, resume.identity("m", {}, plain)) is not None


def test_the_options_reach_the_run_and_the_settings():
    args = build_parser().parse_args(
        ["train", "m", "--out", "x.pt", "--init", "a.pt", "--train-only", "score_head",
         "--train-only", "focal", "--beta", "0", "--gamma", "0.25"]
    )  # fmt: skip
    s = _settings(args)
    assert str(args.init) == "a.pt" and s.train_only == ("score_head", "focal")
    assert (s.beta, s.gamma) == (0.0, 0.25)
    assert TrainSettings.from_dict({"train_only": ["head"]}).train_only == ("head",)
    with pytest.raises(MpbenchError, match="train_only must be parameter-name prefixes"):
        TrainSettings(train_only=("",))


def test_the_training_summary_names_the_start_of_a_second_stage(tmp_path, cache, first):
    from mpbench.models.checkpoint import read_checkpoint, training_summary

    _stage2(tmp_path / "b.pt", cache, first, train_only=("head",))
    summary = training_summary(read_checkpoint(tmp_path / "b.pt"))
    assert summary["init"] == digest_file(first) and summary["init_epoch"] == 1
    assert "init" not in training_summary(read_checkpoint(first))
