"""K as data (`--k`): a model is scored at every K asked up to its modes, tables get the columns
asked for with a note where a model has too few modes, and a run folder of other Ks is refused
(`train --k`: tests/train/test_train_k.py)."""

from __future__ import annotations

import argparse
import csv
import io

import numpy as np
import pytest

from baselines.constant_velocity import ConstantVelocity
from mpbench.cli.options import ks_of
from mpbench.core.contract import Prediction
from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1
from mpbench.report.accuracy import accuracy_table
from mpbench.run.records import RunFile
from tests.cli.common import SYN, assert_one_line_error, run
from tests.registry_util import temp_model
from tests.report.helpers import md_rows

NOTE = "— : model test_three has 3 modes, fewer than K = 6"


class ThreeModes(ConstantVelocity):
    """Three speed scalings of constant velocity, the middle one most probable."""

    modes = 3

    def predict(self, scenes, maps=None):
        p = super().predict(scenes, maps)
        last = np.stack([s.xy_obs[s.focal, -1] for s in scenes])[:, None, None]
        scale = np.array([0.8, 1.0, 1.2])[None, :, None, None]
        t = last + (p.trajectories - last) * scale
        return Prediction(t, np.tile([0.25, 0.5, 0.25], (len(scenes), 1)), p.scene_ids)


@pytest.mark.parametrize(
    ("text", "ks"), [("1,3,6", (1, 3, 6)), ("6, 1,6", (1, 6)), ("3", (3,)), (None, None)]
)
def test_k_values_are_read_sorted_and_distinct(text, ks):
    assert ks_of(argparse.Namespace(k=text)) == ks


@pytest.mark.parametrize(
    ("text", "why"),
    [("1,x", "'x' is not an integer"), ("0,6", "at least 1"), ("", "give K values"),
     ("1,,6", "an empty value"), ("2.5", "'2.5' is not an integer")],
)  # fmt: skip
def test_bad_k_is_one_line_naming_it(text, why):
    with pytest.raises(MpbenchError, match=why) as e:
        ks_of(argparse.Namespace(k=text))
    assert str(e.value).startswith(f"--k {text!r}") and "\n" not in str(e.value)


def test_bad_k_on_the_command_line(capsys, tmp_path):
    code, _, err = run(capsys, "run", "--model", "constant_velocity", "--k", "1,-3",
                       "--out", str(tmp_path))  # fmt: skip
    assert code == 2
    assert_one_line_error(err, "--k", "at least 1")


def test_a_three_mode_model_is_scored_at_k3_not_k6(capsys, tmp_path):
    """The issue's Done-when: `--k 1,3,6` scores a 3-mode model at K = 1 and 3; its K = 6 cells
    are empty with a note saying why; a 6-mode model is scored at all three; resuming the folder
    with other Ks is refused, naming --k."""
    out, cache = tmp_path / "run", tmp_path / "cache"
    args = ("--suite", "accuracy", "--data", SYN, "--cache-dir", str(cache), "--out", str(out))
    with temp_model("test_three", ThreeModes, modes=3):
        code, _, _ = run(capsys, "run", "--model", "test_three", "--model", "nearest_neighbour",
                         "--k", "1,3,6", *args)  # fmt: skip
        assert code == 0
        recs = RunFile.load(out).select("accuracy")
        assert {r.k for r in recs if r.model == "test_three"} == {1, 3, None}
        assert {r.k for r in recs if r.model == "nearest_neighbour"} == {1, 3, 6, None}
        md = accuracy_table(RunFile.load(out), "md")
        head, *rows = md_rows(md)
        assert [h for h in head if h.startswith("K=")][2:4] == ["K=3 minADE (m)", "K=3 minFDE (m)"]
        three = next(r for r in rows if r[0] == "test_three")
        k6 = [i for i, h in enumerate(head) if h.startswith("K=6")]
        assert len(k6) == 4 and {three[i] for i in k6} == {"—"}
        assert all(three[i] != "—" for i, h in enumerate(head) if h.startswith("K=3"))
        tex_note = NOTE.replace("—", "---").replace("_", r"\_")
        assert f"- {NOTE}" in md and tex_note in accuracy_table(RunFile.load(out), "tex")
        table = list(csv.DictReader(io.StringIO(accuracy_table(RunFile.load(out), "csv"))))
        assert table[0]["K3_minFDE"] and table[0]["K6_minFDE"] == ""
        code, paper, _ = run(capsys, "table", str(out), "--style", "paper", "--format", "md")
        assert code == 0 and "K=3 minFDE (m)" in md_rows(paper)[0]
        code, _, err = run(capsys, "run", "--model", "test_three", *args)
    assert code == 2
    assert_one_line_error(err, "--k 1,3,6 there, 1,6 now")


def test_the_default_run_scores_a_three_mode_model_at_its_own_k(capsys, tmp_path):
    """Without --k (K = 1, 6), a 3-mode model is scored at K = 1 and at its own K = 3
    (`Task.ks_for`): its row has minADE@3 / minFDE@3 and K = 1 cells, — at K = 6; a 6-mode
    model is scored at 1 and 6 only, its K = 3 cells — with a note saying why."""
    assert AV1.ks_for(3) == (1, 3) and AV1.ks_for(6) == AV1.ks_for(8) == (1, 6)
    assert AV1.with_ks((3, 6)).ks_for(1) == (1,) and AV1.with_ks((1, 3, 6)).ks_for(3) == (1, 3)
    out = tmp_path / "run"
    args = ("--suite", "accuracy", "--data", SYN, "--cache-dir", str(tmp_path / "c"))
    with temp_model("test_three", ThreeModes, modes=3):
        code, _, _ = run(capsys, "run", "--model", "test_three", "--model", "nearest_neighbour",
                         *args, "--out", str(out))  # fmt: skip
    assert code == 0
    recs = RunFile.load(out).select("accuracy")
    assert {r.k for r in recs if r.model == "test_three"} == {1, 3, None}
    assert {r.k for r in recs if r.model == "nearest_neighbour"} == {1, 6, None}
    md = accuracy_table(RunFile.load(out), "md")
    head, *rows = md_rows(md)
    three = next(r for r in rows if r[0] == "test_three")
    nn = next(r for r in rows if r[0] == "nearest_neighbour")
    at = {k: [i for i, h in enumerate(head) if h.startswith(f"K={k} ")] for k in (1, 3, 6)}
    assert [head[i] for i in at[3]][:2] == ["K=3 minADE (m)", "K=3 minFDE (m)"]
    assert all(three[i] != "—" for i in at[1] + at[3]) and {three[i] for i in at[6]} == {"—"}
    assert {nn[i] for i in at[3]} == {"—"} and all(nn[i] != "—" for i in at[1] + at[6])
    assert f"- {NOTE}" in md
    assert "- — at K = 3: not a K of this run (K = 1, 6); the models of 3 modes" in md
    from mpbench.report.breakdown import breakdown_table
    from mpbench.report.runtime_table import accuracy_metric

    assert accuracy_metric(RunFile.load(out), "test_three") == ("minFDE", 3)
    assert "minFDE at K=3 or 6, FDE at K=1" in breakdown_table(RunFile.load(out), 0).caption


def test_score_a_file_at_k_1_3(capsys, tmp_path):
    """`score --k 1,3` of a 3-mode file: records at K = 1 and 3, columns K=1 and K=3 only."""
    from mpbench.data.bulk import LoadOptions
    from mpbench.data.evalset import load_eval_set

    opts = LoadOptions(cache_dir=tmp_path / "cache", progress=False)
    scenes = load_eval_set(SYN, "test", opts).scenes
    pred = ThreeModes(AV1).predict(scenes)
    path = tmp_path / "three.npz"
    np.savez(path, scene_id=np.array(pred.scene_ids), trajectories=pred.trajectories,
             probabilities=pred.probabilities)  # fmt: skip
    where = ("--cache-dir", str(tmp_path / "cache"), "--out", str(tmp_path / "s"))
    code, out, _ = run(capsys, "score", "--data", SYN, "--pred", str(path), "--k", "1,3", *where)
    assert code == 0
    recs = RunFile.load(tmp_path / "s").select("accuracy")
    assert {r.k for r in recs} == {1, 3, None}
    head = md_rows(accuracy_table(RunFile.load(tmp_path / "s"), "md"))[0]
    assert {h.split()[0] for h in head if h.startswith("K=")} == {"K=1", "K=3"}
    assert "fewer than K" not in out


def test_the_runtime_block_and_pareto_plot_follow_the_runs_ks(tmp_path):
    from mpbench.report.plots import pareto_panels
    from mpbench.report.runtime_table import accuracy_metric
    from mpbench.run.records import RunHeader

    task = AV1.with_ks((1, 3, 6)).to_json()
    run = RunFile.open(tmp_path, RunHeader("synthetic", "test", "0" * 32, "none", {}, task=task))
    run.add([], {"three": {"modes": 3}, "six": {"modes": 6}, "one": {"modes": 1}})
    got = {m: accuracy_metric(run, m) for m in ("three", "six", "one")}
    assert got == {"three": ("minFDE", 3), "six": ("minFDE", 6), "one": ("FDE", 1)}
    assert [k for _, k, _ in pareto_panels(run.header.task_obj().ks)] == [1, 3, 6]
