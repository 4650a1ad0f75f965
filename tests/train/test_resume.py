"""`mpbench train --resume`: a killed training goes on after its last finished epoch and ends
with the checkpoint of an uninterrupted run; a state of another run is a one-line error."""

from __future__ import annotations

import pytest
import torch

from mpbench.core.errors import MpbenchError
from mpbench.data.bulk import LoadOptions
from mpbench.train import TrainSettings, read_checkpoint, resume, train, trainer
from mpbench.train.resume import state_path
from tests.train.standin import DATA, cache_fixture, registered  # noqa: F401 (fixtures)

EPOCHS = 4


def _train(out, cache, resume=False, **kw):
    settings = TrainSettings(**{"epochs": EPOCHS, "batch": 16, "max_scenes": 32,
                                "patience": None, **kw})  # fmt: skip
    return train("standin_train", DATA, "auto", out, settings, resume=resume,
                 load_options=LoadOptions(cache_dir=cache), progress=False)  # fmt: skip


def _killed_after(epochs: int, monkeypatch):
    """Make validation raise (as a kill would stop the process) once `epochs` have finished."""
    real, calls = trainer.evaluate, []

    def dying(*a, **kw):
        calls.append(1)
        if len(calls) > epochs:
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(trainer, "evaluate", dying)
    return lambda: monkeypatch.setattr(trainer, "evaluate", real)


def _without_seconds(history):
    return [{k: v for k, v in r.items() if not k.endswith("_seconds")} for r in history]


def test_a_killed_training_resumes_to_the_uninterrupted_checkpoint(tmp_path, cache, monkeypatch):
    whole = _train(tmp_path / "whole.pt", cache)
    out = tmp_path / "cut.pt"
    revive = _killed_after(2, monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        _train(out, cache)
    assert state_path(out).is_file()
    revive()
    resumed = _train(out, cache, resume=True)
    assert resumed["resumed_after"] == [2] and len(resumed["history"]) == EPOCHS
    assert _without_seconds(resumed["history"]) == _without_seconds(whole["history"])
    a = read_checkpoint(tmp_path / "whole.pt")["state_dict"]
    b = read_checkpoint(out)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not state_path(out).exists()  # removed once the checkpoint is final
    stretches = read_checkpoint(out)["trained_by"]  # the code of the start and of the resume
    assert [s["after_epoch"] for s in stretches] == [0, 2]
    assert all(s["model"]["module"] == "tests.train.standin" for s in stretches)
    assert all("git_sha" in s["trainer"] and s["started"].endswith("+00:00") for s in stretches)
    assert [s["after_epoch"] for s in whole["trained_by"]] == [0]


def test_resume_without_a_state_starts_afresh(tmp_path, cache):
    info = _train(tmp_path / "m.pt", cache, resume=True, epochs=1)
    assert "resumed_after" not in info and len(info["history"]) == 1


def test_a_state_of_other_settings_or_a_damaged_one_is_a_one_line_error(
    tmp_path, cache, monkeypatch
):
    out = tmp_path / "m.pt"
    revive = _killed_after(1, monkeypatch)
    with pytest.raises(KeyboardInterrupt):
        _train(out, cache)
    revive()
    with pytest.raises(MpbenchError, match=r"another run \(it differs in settings\)") as e:
        _train(out, cache, resume=True, lr=5e-4)
    assert "\n" not in str(e.value) and str(state_path(out)) in str(e.value)
    state_path(out).write_bytes(b"not a state")
    with pytest.raises(MpbenchError, match="not a readable resume state"):
        _train(out, cache, resume=True)


def test_a_state_written_before_a_setting_existed_resumes_at_its_default(tmp_path):
    """An upgrade that adds a setting (as rank_temperature was added) keeps a training in
    progress resumable when the setting is at its default, and not when it is changed; a state
    written before the stretches' code was kept resumes without it."""
    ident = resume.identity("m", {}, {"settings": vars(TrainSettings()), "task": "av2"})
    old = {**ident, "settings": {k: v for k, v in ident["settings"].items()
                                 if k != "rank_temperature"}}  # fmt: skip
    state = resume.LoopState(epoch=3, module={}, optimizer={}, plateau={}, history=[],
                             best=None, best_state=None)  # fmt: skip
    path = tmp_path / "m.resume.pt"
    resume.save(path, state, old)
    blob = torch.load(path, weights_only=True)
    del blob["trained_by"]  # nor did it keep the code of its stretches then
    torch.save(blob, path)
    loaded = resume.load(path, ident)
    assert (loaded.epoch, loaded.trained_by) == (3, [])
    del blob["history"]  # a key every state holds: not a state
    torch.save(blob, path)
    with pytest.raises(MpbenchError, match=r"is not a resume state \(no history\)"):
        resume.load(path, ident)
    changed = resume.identity(
        "m", {}, {"settings": vars(TrainSettings(rank_temperature=2.0)), "task": "av2"}
    )
    with pytest.raises(MpbenchError, match=r"differs in settings"):
        resume.load(path, changed)


def test_resuming_a_finished_training_keeps_its_result(tmp_path, cache, monkeypatch):
    """`--resume` after the training ended trains no epoch and keeps the same weights (it
    trained again from scratch over them); with other settings it trains afresh."""
    out = tmp_path / "m.pt"
    first = _train(out, cache, epochs=2)
    weights = read_checkpoint(out)["state_dict"]

    def no_epochs(*a, **kw):
        raise AssertionError("an epoch was trained")

    monkeypatch.setattr(trainer.Trainer, "epoch", no_epochs)
    before = out.read_bytes()
    again = _train(out, cache, resume=True, epochs=2)
    assert out.read_bytes() == before  # left as it is: it keeps the code that trained it
    assert again["trained_by"] == first["trained_by"]
    assert _without_seconds(again["history"]) == _without_seconds(first["history"])
    assert (again["epoch"], again["stopped"]) == (first["epoch"], first["stopped"])
    kept = read_checkpoint(out)["state_dict"]
    assert all(torch.equal(weights[k], kept[k]) for k in weights)
    with pytest.raises(AssertionError, match="an epoch was trained"):
        _train(out, cache, resume=True, epochs=2, lr=5e-4)
