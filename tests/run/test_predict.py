"""`mpbench predict`: a split's predictions written as a submission that `mpbench score` scores to
exactly the numbers `mpbench run` gives the model; excluded scenes counted and named; bad
requests one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from baselines.constant_velocity import ConstantVelocity
from mpbench.cli import main
from mpbench.core.contract import Prediction
from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2, Task
from mpbench.data.bulk import LoadOptions, LoadResult
from mpbench.data.sources import register_source
from mpbench.eval.metrics import MetricSettings
from mpbench.run.predict import predict_split
from mpbench.run.score import score_predictions
from mpbench.run.suites import run_accuracy
from tests.av2_scenarios import write_scenarios
from tests.registry_util import temp_model
from tests.run.test_runner import DATA, SixModes, opts  # noqa: F401 (a fixture)
from tests.run.test_score import REAL_AV2, metrics
from tests.scenes import make_scene


class Fan:
    """Six modes for any task: constant velocity at six speed scalings, fixed probabilities."""

    modes = 6
    SCALES = np.array([0.6, 0.8, 1.0, 1.1, 1.2, 1.4])
    PROBS = np.array([0.1, 0.05, 0.4, 0.25, 0.1, 0.1])

    def __init__(self, task: Task = AV1):
        self.task, self.cv = task, ConstantVelocity(task)

    def predict(self, scenes, maps=None):
        p = self.cv.predict(scenes, maps)
        last = np.stack([s.xy_obs[s.focal, -1] for s in scenes])[:, None, None]
        t = last + (p.trajectories - last) * self.SCALES[None, :, None, None]
        return Prediction(t, np.tile(self.PROBS, (len(scenes), 1)), p.scene_ids)


class Fan9(Fan):
    """Nine modes (more than the leaderboard's six), summing to 1, the most probable not first:
    its submission keeps six, renormalised over them (to 0.8)."""

    modes = 9
    SCALES = np.linspace(0.5, 1.5, 9)
    PROBS = np.array([0.05, 0.1, 0.2, 0.05, 0.15, 0.1, 0.15, 0.1, 0.1])


def _same_numbers(run, name, ran, model):
    for k in (1, 6):
        want, got = metrics(ran, model, k), metrics(run, name, k)
        assert set(got) == set(want) and want, k
        for m in want:
            assert got[m] == pytest.approx(want[m], rel=1e-12, abs=1e-12, nan_ok=True), (k, m)


def test_npz_scores_as_run(tmp_path, opts):  # noqa: F811
    """AV1 on the synthetic world: constant velocity and a fitted six-mode model, predicted on
    test through the CLI, scored back: the numbers `run` gives them."""
    with temp_model("test_six", SixModes, modes=6):
        ran = run_accuracy(
            ["constant_velocity", "test_six"], data=DATA, out=tmp_path / "run", load_options=opts
        )
        for model in ("constant_velocity", "test_six"):
            out = tmp_path / f"{model}.npz"
            argv = ["predict", model, "--data", DATA, "--split", "test", "--out", str(out)]
            assert main([*argv, "--cache-dir", str(opts.cache_dir)]) == 0
            run = score_predictions(
                DATA, out, out=tmp_path / "run", name=f"file_{model}", load_options=opts
            )
            if model == "constant_velocity":
                assert {r.k for r in run.records if r.model == f"file_{model}"} == {1, None}
                assert metrics(run, "file_constant_velocity") == pytest.approx(
                    metrics(ran, "constant_velocity"), rel=1e-12, nan_ok=True
                )
            else:
                _same_numbers(run, f"file_{model}", ran, model)
    assert SixModes.fitted_on and all("-train-" in sid for sid in SixModes.fitted_on)


@pytest.fixture(scope="module")
def av2_source(tmp_path_factory):
    folder = tmp_path_factory.mktemp("av2")
    ids = write_scenarios(folder, 5, seed=8, n_test=2)
    lo = LoadOptions(cache_dir=tmp_path_factory.mktemp("cache"), progress=False)
    return f"av2:{folder}", lo, ids


def test_av2_submission_scores_as_run(tmp_path, av2_source, capsys):
    """AV2: the six-mode fan on random scenarios, two of them test-split ones without a future:
    all seven are predicted (the challenge parquet: focal tracks, 60 steps, probabilities summing
    to 1, most probable first); scored on the five with futures, the numbers of `run`."""
    data, lo, ids = av2_source
    with temp_model("test_fan", lambda task: Fan(task), modes=6):
        ran = run_accuracy(
            ["test_fan"],
            data=data,
            split="all",
            map_spec="none",
            out=tmp_path / "run",
            load_options=lo,
            settings=MetricSettings.for_task(AV2),  # what `mpbench run` passes for av2 data
        )
        assert ran.header.task_obj() == AV2
        out = tmp_path / "fan.parquet"
        argv = ["predict", "test_fan", "--data", data, "--split", "all", "--out", str(out)]
        assert main([*argv, "--map", "none", "--cache-dir", str(lo.cache_dir)]) == 0
    assert "7 scenes x 6 modes of test_fan on split all (AV2 task" in capsys.readouterr().out
    df = pd.read_parquet(out)
    assert sorted(set(df["scenario_id"])) == sorted(ids) and len(df) == 7 * 6
    sums = df.groupby("scenario_id")["probability"].sum()
    np.testing.assert_allclose(sums, 1.0, rtol=0, atol=1e-12)
    for _, rows in df.groupby("scenario_id"):  # most probable first, ties in the model's order
        want = Fan.PROBS[[2, 3, 0, 4, 5, 1]]
        np.testing.assert_allclose(rows["probability"], want, rtol=1e-15)
    assert {len(x) for x in df["predicted_trajectory_x"]} == {60}
    for sid in ids:  # the focal track, from the scenario file itself
        raw = pq.read_table(next(Path(data[4:]).glob(f"{sid}/*.parquet")))
        focal = raw["focal_track_id"][0].as_py()
        assert set(df.loc[df["scenario_id"] == sid, "track_id"]) == {focal}
    run = score_predictions(
        data, out, split="all", map_spec="none", out=tmp_path / "run", load_options=lo
    )
    assert run.header.n_scenes == 5 and run.header.n_excluded == 2
    _same_numbers(run, "fan", ran, "test_fan")


def test_more_than_six_modes_score_as_run(tmp_path, av2_source):
    """AV2, nine modes: `run` and predict -> score give the same numbers, brier-minFDE included
    (one rule: the six kept renormalised); the file holds six modes per scenario, whose
    probabilities are the model's top six divided by their sum (0.8)."""
    data, lo, _ = av2_source
    with temp_model("test_fan9", lambda task: Fan9(task), modes=9):
        ran = run_accuracy(
            ["test_fan9"],
            data=data,
            split="all",
            map_spec="none",
            out=tmp_path / "run",
            load_options=lo,
            settings=MetricSettings.for_task(AV2),
        )
        out = tmp_path / "fan9.parquet"
        predict_split("test_fan9", data, out, split="all", map_spec="none", load_options=lo)
    df = pd.read_parquet(out)
    top6 = np.sort(Fan9.PROBS)[::-1][:6]
    for _, rows in df.groupby("scenario_id"):
        np.testing.assert_allclose(rows["probability"], top6 / top6.sum(), rtol=1e-15)
    run = score_predictions(
        data, out, split="all", map_spec="none", out=tmp_path / "run", load_options=lo
    )
    assert "brier-minFDE" in metrics(run, "fan9", 6)
    _same_numbers(run, "fan9", ran, "test_fan9")


_SCENES: list = []


@register_source("predtest")
def _predtest(arg: str, options) -> LoadResult:
    """A source over the scenes a test put in _SCENES."""
    return LoadResult(spec=f"predtest:{arg}", scenes=list(_SCENES), content_hash="predtest")


def test_excluded_scenes_are_counted_and_named(tmp_path, capsys):
    """By hand: four scenes; one has 10 observed steps (< 20), one's focal agent is unseen in
    the last 20 observed: both left out, counted and named; the file holds the other two."""
    short = make_scene(t_obs=10, scene_id="101")
    gone = make_scene(t_obs=30, scene_id="102")
    gone.valid[gone.focal, 10:30] = False
    gone.xy[gone.focal, 10:30] = np.nan
    _SCENES[:] = [make_scene(scene_id="100"), short, gone, make_scene(scene_id="103", seed=1)]
    out = tmp_path / "cv.npz"
    res = predict_split("constant_velocity", "predtest:x", out, split="all")
    assert (res.n_scenes, res.modes, res.fmt) == (2, 1, "npz")
    assert res.excluded == {
        "fewer than 20 observed steps": 1,
        "focal agent not observed in the last 20 steps": 1,
    }
    assert "fewer than 20 observed steps (1: 101)" in res.note
    assert "focal agent not observed in the last 20 steps (1: 102)" in res.note
    assert "excluded 2 of 4 scenes" in res.text()
    assert list(np.load(out)["scene_id"]) == ["100", "103"]
    _SCENES[:] = [short]
    with pytest.raises(MpbenchError, match="split all of predtest:x: no scene can be predicted"):
        predict_split("constant_velocity", "predtest:x", out, split="all")


class _Doubled(ConstantVelocity):
    """Constant velocity with scene 201's probability 2: not summing to 1."""

    def predict(self, scenes, maps=None):
        p = super().predict(scenes, maps)
        scale = np.array([2.0 if s.scene_id == "201" else 1.0 for s in scenes])[:, None]
        return Prediction(p.trajectories, p.probabilities * scale, p.scene_ids)


def test_renormalised_scenes_are_said(tmp_path, capsys):
    """By hand: of two scenes, 201's probability is 2: written renormalised (1), and said."""
    _SCENES[:] = [make_scene(scene_id="200"), make_scene(scene_id="201", seed=1)]
    with temp_model("test_doubled", _Doubled):
        predict_split("test_doubled", "predtest:x", tmp_path / "d.npz", split="all")
    err = capsys.readouterr().err
    assert "test_doubled: the probabilities of 1 of 2 scenes do not sum to 1 (off by more " in err
    assert "written renormalised: 201" in err
    np.testing.assert_array_equal(np.load(tmp_path / "d.npz")["probabilities"], [[1.0], [1.0]])


def test_h5_when_h5py_is_installed(tmp_path):
    """argoverse-api's h5 for integer-named AV1 scenes (skipped without h5py)."""
    h5py = pytest.importorskip("h5py")
    _SCENES[:] = [make_scene(scene_id="2645"), make_scene(scene_id="17", seed=3)]
    res = predict_split("constant_velocity", "predtest:x", tmp_path / "cv.h5", split="all")
    assert res.fmt == "h5"
    with h5py.File(tmp_path / "cv.h5", "r") as f:
        rows = f["argoverse_forecasting"][:]
    assert rows.shape == (2 * 30, 4)
    assert list(np.unique(rows[:, 0])) == [17.0, 2645.0]
    np.testing.assert_array_equal(rows[:, 3], 1.0)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--out", "{tmp}/x.parquet"], "challenge submission parquet is for the av2 task, not av1"),
        (["--out", "{tmp}/x.npz", "--split", "train"], "fits on the train split"),
        (["--out", "{tmp}/x.npz", "--checkpoint", "{tmp}/none.pt"], "none.pt: no such file"),
        (["--out", "{tmp}/x.txt"], "give a file ending in .npz"),
        (["--out", "{tmp}/x.npz", "--task", "obs=0,horizon=3"], "obs must be at least 2"),
    ],
    ids=["parquet_for_av1", "fit_on_train", "no_checkpoint", "suffix", "bad_task"],
)
def test_bad_requests(tmp_path, capsys, argv, message):
    """Each is one line on stderr, exit status 2, no file written."""
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    with temp_model("test_six", SixModes, modes=6):
        code = main(["predict", "test_six", "--data", DATA, "--no-cache", *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1
    assert not list(tmp_path.glob("x.*"))


def test_h5_without_h5py_is_one_line(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "h5py", None)
    code = main(["predict", "constant_velocity", "--data", DATA, "--out", str(tmp_path / "a.h5")])
    err = capsys.readouterr().err
    assert code == 2 and "needs h5py, which is not installed" in err and err.count("\n") == 1


@pytest.mark.shared
def test_real_test_split_scenario(tmp_path):
    """The real test-split scenario (50 observed steps, no future): a valid submission for it,
    the focal track of its file, 60 steps, the one mode's probability 1."""
    hits = sorted(REAL_AV2.glob("0a0af725*/scenario_*.parquet")) if REAL_AV2.is_dir() else []
    if not hits:
        pytest.skip(f"the Argoverse 2 test-split scenario 0a0af725… is not under {REAL_AV2}")
    raw = pq.read_table(hits[0])
    lo = LoadOptions(cache_dir=tmp_path / "cache", progress=False)
    with temp_model("test_cv_task", lambda task: ConstantVelocity(task)):
        res = predict_split(
            "test_cv_task",
            f"av2:{hits[0].parent}",
            tmp_path / "sub.parquet",
            split="all",
            load_options=lo,
        )
    assert res.task == AV2 and res.n_scenes == 1 and res.note is None
    df = pd.read_parquet(tmp_path / "sub.parquet")
    assert list(df["scenario_id"]) == [raw["scenario_id"][0].as_py()]
    assert list(df["track_id"]) == [raw["focal_track_id"][0].as_py()]
    assert list(df["probability"]) == [1.0] and len(df["predicted_trajectory_x"][0]) == 60
