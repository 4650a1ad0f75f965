"""The accuracy runner: models through the registry, scenes through models, records out."""

from __future__ import annotations

from dataclasses import replace
from typing import ClassVar

import numpy as np
import pytest

from baselines.constant_velocity import ConstantVelocity
from mpbench.core.contract import Prediction
from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1
from mpbench.data.bulk import LoadOptions
from mpbench.data.evalset import exclusion_reason, load_eval_set
from mpbench.run.records import Record, RunFile
from mpbench.run.suites import run_accuracy
from tests.registry_util import temp_model

DATA = "synthetic:scenes=40,seed=2"  #: 32 train, 4 val, 4 test scenes
K1 = {"ADE", "FDE", "MR", "DAC"}
K6 = {"minADE", "minFDE", "MR", "p-minADE", "p-minFDE", "p-MR", "brier-minFDE", "DAC"}
#: Runtimes of the tests about weights and resuming: no MODEL@RUNTIME rows (each int8 row
#: exports and quantises the model again; test_several_checkpoints... scores them per seed).
EXACT = ("torch-eager",)


@pytest.fixture(scope="module")
def opts(tmp_path_factory) -> LoadOptions:
    return LoadOptions(cache_dir=tmp_path_factory.mktemp("cache"), progress=False)


@pytest.fixture(scope="module")
def test_ids(opts) -> list[str]:
    return [s.scene_id for s in load_eval_set(DATA, "test", opts).scenes]


class FailsOn(ConstantVelocity):
    """Constant velocity that raises on one scene id."""

    def __init__(self, scene_id: str):
        super().__init__()
        self.scene_id = scene_id

    def predict(self, scenes, maps=None):
        if any(s.scene_id == self.scene_id for s in scenes):
            raise RuntimeError("boom")
        return super().predict(scenes, maps)


class NanOn(FailsOn):
    def predict(self, scenes, maps=None):
        p = ConstantVelocity.predict(self, scenes, maps)
        t = p.trajectories.copy()
        t[[s.scene_id == self.scene_id for s in scenes], 0, 5] = np.nan
        return Prediction(t, p.probabilities, p.scene_ids)


class SixModes(ConstantVelocity):
    """Six speed scalings of constant velocity; `fit` records what it was given."""

    modes = 6
    fitted_on: ClassVar[list[str]] = []

    def fit(self, scenes, maps=None):
        SixModes.fitted_on = [s.scene_id for s in scenes]

    def predict(self, scenes, maps=None):
        p = super().predict(scenes, maps)
        last = np.stack([s.xy_obs[s.focal, -1] for s in scenes])[:, None, None]
        scale = np.array([0.6, 0.8, 1.0, 1.1, 1.2, 1.4])[None, :, None, None]
        t = last + (p.trajectories - last) * scale
        prob = np.tile([0.1, 0.1, 0.4, 0.2, 0.1, 0.1], (len(scenes), 1))
        return Prediction(t, prob, p.scene_ids)


def by(run: RunFile, model: str, k: int | None = 1) -> dict[str, float]:
    return {
        r.metric: r.value
        for r in run.records
        if r.model == model and r.k == k and r.kind == "accuracy"
    }


def test_run_scores_and_records_a_failing_model(tmp_path, opts, test_ids):
    bad = test_ids[2]
    with (
        temp_model("test_fails", lambda: FailsOn(bad)),
        temp_model("test_nan", lambda: NanOn(test_ids[1])),
    ):
        run = run_accuracy(
            ["test_fails", "constant_velocity", "test_nan"],
            data=DATA,
            out=tmp_path,
            load_options=opts,
            batch=3,
        )
    errors = {e.model: e for e in run.errors}
    assert set(errors) == {"test_fails", "test_nan"}
    assert errors["test_fails"].scene_id == bad and "boom" in errors["test_fails"].message
    assert errors["test_nan"].scene_id == test_ids[1] and "NaN" in errors["test_nan"].message
    cv = by(run, "constant_velocity")
    assert set(cv) == K1 and 0 < cv["ADE"] < cv["FDE"]
    assert all(r.n == 4 and r.split == "test" for r in run.select() if r.k is not None)
    timing = by(run, "constant_velocity", None)
    # constant velocity's fit does nothing: not run
    assert set(timing) == {"predict_s", "renormalised_scenes"}
    assert not run.done("test_fails") and run.done("constant_velocity")
    on_disk = RunFile.load(tmp_path / "run.json")
    assert on_disk.records == run.records and on_disk.errors == run.errors
    assert on_disk.models["constant_velocity"]["input_kind"] == "Traj."
    assert on_disk.header.n_scenes == 4 and on_disk.header.n_with_map == 4


def test_fit_on_train_and_k6(tmp_path, opts, test_ids):
    with temp_model("test_six", SixModes, modes=6):
        run = run_accuracy(["test_six"], data=DATA, out=tmp_path, load_options=opts)
    assert len(SixModes.fitted_on) == 32
    assert all("-train-" in i for i in SixModes.fitted_on)
    assert set(by(run, "test_six", 6)) == K6
    timed = {"fit_s", "predict_s", "mode_top1", "renormalised_scenes"}
    assert set(by(run, "test_six", None)) == timed
    k6 = by(run, "test_six", 6)
    assert k6["minFDE"] <= by(run, "test_six")["FDE"]
    crit = {r.metric: r.min_criterion for r in run.select() if r.k == 6}
    assert crit["minADE"] == "fde" and crit["DAC"] is None
    assert run.header.train_content_hash and any("train" in n for n in run.header.notes)


def test_fit_refused_when_evaluating_train(tmp_path, opts):
    with temp_model("test_six", SixModes, modes=6):
        run = run_accuracy(["test_six"], data=DATA, split="train", out=tmp_path, load_options=opts)
    assert [e.model for e in run.errors] == ["test_six"]
    assert "train split" in run.errors[0].message


def test_no_train_split_for_models_without_fit(tmp_path, opts):
    """Constant velocity has no fit: the train split is never loaded for it."""
    run = run_accuracy(["constant_velocity"], data=DATA, out=tmp_path, load_options=opts)
    assert not any("fitted on" in n for n in run.header.notes)
    assert not any(r.metric == "fit_s" for r in run.records)


def test_empty_split(tmp_path, opts):
    with pytest.raises(MpbenchError, match="split test of synthetic:scenes=1 has no scenes"):
        run_accuracy(
            ["constant_velocity"], data="synthetic:scenes=1", out=tmp_path, load_options=opts
        )
    assert not (tmp_path / "run.json").exists()


def test_unknown_model_pattern(tmp_path, opts):
    with pytest.raises(MpbenchError, match=r"'constant_velocty'.*did you mean constant_velocity"):
        run_accuracy(["constant_velocty"], data=DATA, out=tmp_path, load_options=opts)
    with pytest.raises(MpbenchError, match="matches no registered model"):
        run_accuracy(["nothing.*"], data=DATA, out=tmp_path, load_options=opts)


def test_package_pattern(tmp_path, opts):
    run = run_accuracy(["baselines.constant_*"], data=DATA, out=tmp_path, load_options=opts)
    assert run.done("constant_velocity")


def test_exclusion(opts):
    s = load_eval_set(DATA, "test", opts).scenes[0]
    assert exclusion_reason(s, AV1) is None
    s.valid = s.valid.copy()
    s.valid[s.focal, s.t_obs + 4] = False
    assert "not all observed" in exclusion_reason(s, AV1)
    s.valid[s.focal, s.t_obs + 4] = True
    s.xy = s.xy[:, : s.t_obs + 10]
    s.valid = s.valid[:, : s.t_obs + 10]
    assert "fewer than 30 future steps" in exclusion_reason(s, AV1)


def test_no_evaluable_scene(opts, monkeypatch):
    """A split whose scenes have no future (a test split) is an error saying why."""
    from mpbench.data import sources

    real = sources.load_source

    def short_future(spec, split, options=None):
        res = real(spec, split, options)
        res.scenes = list(res.scenes)  # a Dataset's scenes are fresh views at every read
        for s in res.scenes:
            s.xy, s.valid = s.xy[:, : s.t_obs + 29], s.valid[:, : s.t_obs + 29]
        return res

    monkeypatch.setattr(sources, "load_source", short_future)
    with pytest.raises(MpbenchError, match=r"no scene with 20 observed.*fewer than 30 future"):
        load_eval_set(DATA, "test", opts)


def test_a_test_split_without_futures_is_named(monkeypatch, opts):
    from mpbench.data import sources

    real = sources.load_source

    def no_future(spec, split, options=None):
        res = real(spec, split, options)
        res.scenes = list(res.scenes)  # a Dataset's scenes are fresh views at every read
        for s in res.scenes:
            s.xy, s.valid = s.xy[:, : s.t_obs], s.valid[:, : s.t_obs]
        return res

    monkeypatch.setattr(sources, "load_source", no_future)
    with pytest.raises(MpbenchError, match=r"no future \(a test split\) \(4\)"):
        load_eval_set(DATA, "test", opts)
    assert len(load_eval_set(DATA, "test", opts, need_future=False).scenes) == 4


def test_checkpoint_folder_overrides_shipped_weights(tmp_path, opts):
    """`checkpoints=DIR` loads DIR/<model>.pt and notes it; models it lacks use their own."""
    import torch

    from mpbench.models.registry import create_model

    torch.set_num_threads(1)
    model = create_model("set_transformer", pretrained=False, seed=7)
    model.save_checkpoint(tmp_path / "ckpt" / "set_transformer.pt", {})
    run = run_accuracy(
        ["set_transformer", "constant_velocity"],
        data=DATA,
        out=tmp_path / "r",
        load_options=opts,
        checkpoints=tmp_path / "ckpt",
        runtimes=EXACT,
    )
    assert not run.errors
    assert any("set_transformer: weights from" in n for n in run.header.notes)
    assert not any(n.startswith("constant_velocity: weights") for n in run.header.notes)
    fde = by(run, "set_transformer", 6)["minFDE"]

    retrained = create_model("set_transformer", pretrained=False, seed=8)
    retrained.save_checkpoint(tmp_path / "ckpt" / "set_transformer.pt", {})
    again = {"data": DATA, "out": tmp_path / "r", "load_options": opts,
             "checkpoints": tmp_path / "ckpt", "runtimes": EXACT}  # fmt: skip
    with pytest.raises(MpbenchError, match="set_transformer was measured with other weights"):
        run_accuracy(["set_transformer", "constant_velocity"], **again)
    assert run_accuracy(["constant_velocity"], **again).records  # the others still resume
    redone = run_accuracy(["set_transformer"], **again, redo=["set_transformer"])
    assert by(redone, "set_transformer", 6)["minFDE"] != fde
    assert run_accuracy(["set_transformer"], **again).records == redone.records  # resumes


class Noting(ConstantVelocity):
    """Constant velocity that says how many scenes it saw."""

    def accuracy_notes(self, scenes, maps):
        return [f"saw {len(scenes)} scenes"]


def test_a_models_notes_reach_the_accuracy_table(tmp_path, opts):
    from mpbench.report.accuracy import accuracy_table

    with temp_model("noting", Noting):
        run = run_accuracy(["noting"], data=DATA, out=tmp_path, load_options=opts, map_spec="none")
    assert run.details["accuracy"]["noting"]["notes"] == ["noting: saw 4 scenes"]
    assert "- noting: saw 4 scenes" in accuracy_table(run)


def test_several_checkpoints_of_a_model_are_one_row_of_mean_and_std(tmp_path, opts):
    import shutil

    import torch

    from mpbench.models.base import shipped_checkpoint
    from mpbench.report.accuracy import accuracy_table

    src = shipped_checkpoint("set_transformer", AV1)
    seeds = tmp_path / "ckpts" / "set_transformer"
    seeds.mkdir(parents=True)
    shutil.copy(src, seeds / "seed0.pt")
    ckpt = torch.load(src, weights_only=True)
    gen = torch.Generator().manual_seed(1)
    for key, w in ckpt["state_dict"].items():
        if w.is_floating_point():
            ckpt["state_dict"][key] = w + 0.02 * torch.randn(w.shape, generator=gen)
    torch.save(ckpt, seeds / "seed1.pt")
    run = run_accuracy(
        ["set_transformer"], data=DATA, out=tmp_path / "run", load_options=opts,
        checkpoints=tmp_path / "ckpts",
    )  # fmt: skip
    int8 = {r.model for r in run.records} - {"set_transformer"}
    assert int8 == {"set_transformer@onnxruntime-int8", "set_transformer@torch-int8"}
    assert all(r.n_seeds == 2 for r in run.records if r.model in int8 and r.kind == "accuracy")
    assert len(run.details["runtime-accuracy"]["set_transformer@torch-int8"]) == 2  # per seed
    per_seed = run.details["accuracy"]["set_transformer"]["seeds"]
    assert [p["checkpoint"].rsplit("/", 1)[1] for p in per_seed] == ["seed0.pt", "seed1.pt"]
    each = [p["metrics"]["minFDE@6"] for p in per_seed]
    assert each[0] != each[1]
    (rec,) = [
        r
        for r in run.select("accuracy")
        if r.metric == "minFDE" and r.k == 6 and r.model == "set_transformer"
    ]
    assert rec.n_seeds == 2
    assert rec.value == pytest.approx(np.mean(each))
    assert rec.std == pytest.approx(np.std(each, ddof=1))
    table = accuracy_table(run)
    assert "set_transformer (2 seeds)" in table and f"{rec.value:.2f} ± {rec.std:.2f}" in table
    from mpbench.report.breakdown import breakdown_table

    labels = [row[0] for row in breakdown_table(run).rows]
    assert (
        "set_transformer (2 seeds)" in labels and "set_transformer@torch-int8 (2 seeds)" in labels
    )
    from mpbench.report.training import training_table

    assert "path" not in run.models["set_transformer"]["weights"]  # not one seed's
    assert [p["weights"]["path"] for p in per_seed] == [str(seeds / "seed0.pt"),
                                                        str(seeds / "seed1.pt")]  # fmt: skip
    assert [row[1] for row in training_table(run).rows] == ["seed0.pt", "seed1.pt"]


class Scaled(ConstantVelocity):
    """Constant velocity at `factor` of the speed: new "weights" under one name."""

    factor = 1.0

    def predict(self, scenes, maps=None):
        p = super().predict(scenes, maps)
        last = np.stack([s.xy_obs[s.focal, -1] for s in scenes])[:, None, None]
        return Prediction(last + (p.trajectories - last) * Scaled.factor, p.probabilities,
                          p.scene_ids)  # fmt: skip


def test_redo_measures_a_model_again_and_keeps_the_others(tmp_path, opts, monkeypatch):
    """A re-run into a folder skips what is there, unless `redo` names it: then its old records
    go (in memory first, the file when its new ones are added) and the others stay."""
    with temp_model("test_scaled", Scaled):
        first = run_accuracy(["test_scaled", "constant_velocity"], data=DATA, out=tmp_path,
                             load_options=opts)  # fmt: skip
        monkeypatch.setattr(Scaled, "factor", 2.0)
        kept = run_accuracy(["test_scaled"], data=DATA, out=tmp_path, load_options=opts)
        assert by(kept, "test_scaled") == by(first, "test_scaled")  # skipped: stale
        again = run_accuracy(["test_scaled", "constant_velocity"], data=DATA, out=tmp_path,
                             load_options=opts, redo=["test_*"])  # fmt: skip
        with pytest.raises(MpbenchError, match="--redo 'nope' matches none of the models run"):
            run_accuracy(["test_scaled"], data=DATA, out=tmp_path, load_options=opts,
                         redo=["nope"])  # fmt: skip
    assert by(again, "test_scaled")["FDE"] > by(first, "test_scaled")["FDE"]
    assert by(again, "constant_velocity") == by(first, "constant_velocity")
    on_disk = RunFile.load(tmp_path)
    assert len([r for r in on_disk.records if r.model == "test_scaled"]) == len(
        [r for r in first.records if r.model == "test_scaled"]
    )  # replaced, not appended
    assert {r.session for r in on_disk.records if r.model == "test_scaled"} == {2}


def test_one_checkpoint_in_a_seed_folder_is_a_mean_without_a_spread():
    from mpbench.report.accuracy import accuracy_table
    from mpbench.run.accuracy import mean_over_seeds

    fde = Record("m", "FDE", 2.5, 1, "test", 4)
    (one,) = mean_over_seeds([[fde]])
    assert (one.value, one.std, one.n_seeds) == (2.5, None, 1)
    table = accuracy_table([one])
    assert "m (1 seed)" in table and "±" not in table.split("\n\n")[1]
    (two,) = mean_over_seeds([[fde], [Record("m", "FDE", 3.5, 1, "test", 4)]])
    assert (two.value, two.n_seeds) == (3.0, 2) and two.std == pytest.approx(0.5**0.5)


def test_a_cost_suite_refuses_to_resume_other_weights_too(tmp_path, opts):
    """The cost suites record the weights' digest in the model's meta as well."""
    from mpbench.models.registry import create_model
    from mpbench.profile.settings import CostSettings
    from mpbench.run.suites import run_suites

    ckpt = tmp_path / "ckpt" / "set_transformer.pt"
    create_model("set_transformer", pretrained=False, seed=7).save_checkpoint(ckpt, {})
    cost = replace(CostSettings.of(quick=True), agent_counts=(1, 4))
    kw = {"data": DATA, "out": tmp_path / "r", "load_options": opts, "checkpoints": ckpt.parent,
          "cost": cost}  # fmt: skip
    run = run_suites(["set_transformer"], ("complexity",), **kw)
    assert run.models["set_transformer"]["weights"]["sha1"]
    create_model("set_transformer", pretrained=False, seed=8).save_checkpoint(ckpt, {})
    with pytest.raises(MpbenchError, match="measured with other weights"):
        run_suites(["set_transformer"], ("complexity",), **kw)


def test_a_model_that_no_longer_builds_is_a_one_line_error_on_resume(tmp_path, opts, monkeypatch):
    from mpbench.models.set_transformer import SetTransformer

    run_accuracy(["set_transformer"], data=DATA, out=tmp_path, load_options=opts, runtimes=EXACT)

    def broken(self):
        raise RuntimeError("a layer is gone")

    monkeypatch.setattr(SetTransformer, "build", broken)
    with pytest.raises(MpbenchError, match="cannot check set_transformer's weights against the "
                       "run's: RuntimeError: a layer is gone"):  # fmt: skip
        run_accuracy(["set_transformer"], data=DATA, out=tmp_path, load_options=opts,
                     runtimes=EXACT)  # fmt: skip
