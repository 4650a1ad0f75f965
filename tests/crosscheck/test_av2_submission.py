"""`mpbench predict`'s AV2 challenge parquet (`mpbench.formats.av2_challenge`) read by av2-api's
`ChallengeSubmission.from_parquet`: the scenarios, focal tracks, trajectories and probabilities
the model gave (its six most probable of eight modes, renormalised), and av2-api's terms on that
reading equal to what `mpbench run` and `mpbench score` report."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest

from baselines.constant_velocity import ConstantVelocity
from mpbench.cli import main
from mpbench.core.contract import Prediction
from mpbench.core.task import AV2, Task
from mpbench.data.bulk import LoadOptions
from mpbench.data.sources import load_source
from mpbench.eval.metrics import MetricSettings
from mpbench.run.score import score_predictions
from mpbench.run.suites import run_accuracy
from tests.av2_scenarios import write_scenarios
from tests.crosscheck.official import (
    SUBMISSION,
    focal_future,
    load_scenario,
    official,
    official_terms,
    read_submission,
)
from tests.registry_util import temp_model

N_MODES = 8
MODEL = "test_av2_spread"
#: K -> the metrics mpbench reports at K for the AV2 task -> the term of `official_terms`.
REPORTED = {
    1: {"ADE": "ade", "FDE": "fde", "MR": "miss"},
    6: {"minADE": "ade", "minFDE": "fde", "MR": "miss", "brier-minFDE": "brier_fde"},
}


class Spread:
    """Eight modes for any task: constant velocity at eight speed scalings, with probabilities
    of each scene's own (drawn from its id, summing to 1): the six most probable differ by scene."""

    SCALES = np.linspace(0.5, 1.5, N_MODES)

    def __init__(self, task: Task = AV2):
        self.cv = ConstantVelocity(task)

    def predict(self, scenes, maps=None):
        p = self.cv.predict(scenes, maps)
        last = np.stack([s.xy_obs[s.focal, -1] for s in scenes])[:, None, None]
        t = last + (p.trajectories - last) * self.SCALES[None, :, None, None]
        probs = np.stack(
            [
                np.random.default_rng(zlib.crc32(s.scene_id.encode())).dirichlet(np.ones(N_MODES))
                for s in scenes
            ]
        )
        return Prediction(t, probs, p.scene_ids)


@pytest.fixture(scope="module")
def predicted(tmp_path_factory):
    """Five random scenarios with futures and two test-split ones without; `mpbench predict` of
    the eight-mode model on them (the CLI), `mpbench run` of it, and the options used."""
    official(SUBMISSION)
    folder = tmp_path_factory.mktemp("av2")
    ids = write_scenarios(folder, 5, seed=21, n_test=2)
    data = f"av2:{folder}"
    lo = LoadOptions(cache_dir=tmp_path_factory.mktemp("cache"), workers=1, progress=False)
    out = tmp_path_factory.mktemp("sub") / "spread.parquet"
    runs = tmp_path_factory.mktemp("runs")
    with temp_model(MODEL, lambda task: Spread(task), modes=N_MODES):
        argv = ["predict", MODEL, "--data", data, "--split", "all", "--out", str(out)]
        assert main([*argv, "--map", "none", "--cache-dir", str(lo.cache_dir)]) == 0
        ran = run_accuracy(
            [MODEL],
            data=data,
            split="all",
            map_spec="none",
            out=runs,
            load_options=lo,
            settings=MetricSettings.for_task(AV2),
        )
    return folder, ids, out, ran, lo, runs


def _scenario(folder: Path, sid: str):
    (path,) = (folder / sid).glob("scenario_*.parquet")
    return load_scenario(path)


def test_av2_api_reads_what_the_model_predicted(predicted):
    """Every scenario, futures or not, once, under the focal track of its file (as av2-api reads
    it); the six most probable of the model's eight modes, most probable first, their
    probabilities renormalised to sum to 1; the trajectories bit for bit."""
    folder, ids, out, *_ = predicted
    back = read_submission(out)
    assert sorted(back) == sorted(ids)
    scenes = {s.scene_id: s for s in load_source(f"av2:{folder}", options=predicted[4]).scenes}
    raw = Spread().predict([scenes[sid] for sid in ids])
    for i, sid in enumerate(ids):
        probs, tracks = back[sid]
        assert list(tracks) == [_scenario(folder, sid).focal_track_id]
        (trajs,) = tracks.values()
        keep = np.argsort(-raw.probabilities[i], kind="stable")[:6]
        want_p = raw.probabilities[i, keep] / raw.probabilities[i, keep].sum()
        assert trajs.shape == (6, AV2.horizon, 2)
        np.testing.assert_array_equal(trajs, raw.trajectories[i, keep])
        np.testing.assert_allclose(probs, want_p, rtol=1e-12, atol=0)
        assert np.isclose(1.0, probs.sum())


def _records(run, model: str, k: int) -> dict[str, float]:
    return {r.metric: r.value for r in run.records if r.model == model and r.k == k}


def test_av2_api_scores_the_file_as_run_and_score_do(predicted):
    """av2-api's terms on its reading of the file, against the truth it reads from the scenario
    files (the five with a future): the minADE, minFDE, MR (and brier-minFDE at K = 6) that
    `mpbench run` gives the model and `mpbench score` gives the file."""
    folder, ids, out, ran, lo, runs = predicted
    back = read_submission(out)
    with_future = [sid for sid in ids if len(focal_future(_scenario(folder, sid), AV2.t_obs))]
    assert len(with_future) == 5
    t = np.stack([next(iter(back[sid][1].values())) for sid in with_future])
    p = np.stack([back[sid][0] for sid in with_future])
    truth = np.stack([focal_future(_scenario(folder, sid), AV2.t_obs) for sid in with_future])
    scored = score_predictions(
        f"av2:{folder}", out, split="all", map_spec="none", out=runs, load_options=lo
    )
    for k, wanted in REPORTED.items():
        theirs = official_terms(t, p, truth, k, miss_m=AV2.miss_threshold_m, normalize=False)
        for run, model in ((ran, MODEL), (scored, out.stem)):
            got = _records(run, model, k)
            for name, term in wanted.items():
                want = theirs[term].mean()
                assert got[name] == pytest.approx(want, rel=1e-12, abs=1e-12), (model, k, name)
