"""The metric registry is the one place a metric is added: a throwaway metric registered there
appears in the summary, the records (with the best-mode criterion), the accuracy table's columns
(Markdown, LaTeX, CSV) and the breakdown, and under only the rules it names."""

from __future__ import annotations

import csv
import io
from dataclasses import replace

import numpy as np
import pytest

from mpbench.core.contract import Prediction
from mpbench.core.task import AV1
from mpbench.eval import registry
from mpbench.eval.metrics import NAMES_K, RULES, MetricSettings, score
from mpbench.eval.registry import Chosen, Metric
from mpbench.eval.scoring import chunk_terms
from mpbench.report.accuracy import accuracy_table
from mpbench.report.lookup import pick
from mpbench.run.records import RunFile, RunHeader
from mpbench.run.scored import terms_records
from tests.report.helpers import md_rows
from tests.scenes import make_scene


def _half_fde(c: Chosen) -> np.ndarray:
    return c.fde / 2


def _hits(c: Chosen) -> np.ndarray:
    return (c.fde < 1.0).astype(np.float64)


@pytest.fixture
def extra_metrics():
    """Two metrics for one test: hFDE (a column in metres, broken down, best of K) and Hit
    (higher is better, AV2's rules only, a K > 1 column, no breakdown)."""
    half = Metric("half_fde", _half_fde, "hFDE", "min-hFDE", column_k1="hfde",
                  column_k="min_hfde", unit="m", breakdown=True)  # fmt: skip
    hit = Metric("hit", _hits, None, "Hit", best_of_k=False, rules=("av2",), column_k="hit",
                 lower_is_better=False)  # fmt: skip
    for m in (half, hit):
        registry.register_metric(m)
    try:
        yield half, hit
    finally:
        for m in (half, hit):
            registry.unregister_metric(m.term)


def _predictions(n: int = 4, modes: int = 6):
    scenes = [make_scene(3, seed=i, scene_id=f"s{i}") for i in range(n)]
    truth = np.stack([s.xy_fut[s.focal, : AV1.horizon] for s in scenes])
    rng = np.random.default_rng(1)
    t = truth[:, None] + rng.normal(0, 1.5, (n, modes, AV1.horizon, 2))
    p = np.full((n, modes), 1 / modes)
    return scenes, truth, Prediction(t, p, tuple(s.scene_id for s in scenes))


def test_a_registered_metric_is_in_summary_records_table_and_breakdown(extra_metrics, tmp_path):
    scenes, truth, pred = _predictions()
    av1 = MetricSettings()
    sc = score(pred.trajectories, pred.probabilities, truth, 6, av1)
    assert sc.half_fde == pytest.approx(sc.fde / 2)
    assert av1.names(6) == (*NAMES_K, "min-hFDE") and "hFDE" in av1.names(1)
    assert sc.summary()["min-hFDE"] == pytest.approx(sc.fde.mean() / 2)
    assert "Hit" not in sc.summary()  # AV2's rules only
    assert MetricSettings(rules="av2").names(6)[-2:] == ("min-hFDE", "Hit")
    assert RULES["av1"].p_metrics and not RULES["av2"].p_metrics

    terms = chunk_terms(pred, scenes, None, AV1, MetricSettings(rules="av2"))
    recs = terms_records("m", terms, "test", MetricSettings(rules="av2"))
    assert pick(recs, "m", "hFDE", k=1) == pytest.approx(terms.scores[1].fde.mean() / 2)
    [half6] = [r for r in recs if r.metric == "min-hFDE" and r.group is None]
    [hit6] = [r for r in recs if r.metric == "Hit" and r.group is None]
    assert half6.min_criterion == "fde" and hit6.min_criterion is None  # best_of_k
    groups = {r.group for r in recs if r.metric == "min-hFDE" and r.kind == "breakdown"}
    assert groups and None not in groups
    assert not [r for r in recs if r.metric == "Hit" and r.kind == "breakdown"]

    header = RunHeader("synthetic", "test", "0123456789abcdef", "none", {"rules": "av2"})
    run = RunFile.open(tmp_path, header)
    run.add(recs)
    better = [replace(r, model="n", value=r.value + 0.5) for r in recs]
    run.add(better)
    md = accuracy_table(run, "md")
    head, *rows = md_rows(md)
    assert "K=1 hFDE (m)" in head and "K=6 min-hFDE (m)" in head and "K=6 Hit" in head
    hit_col = head.index("K=6 Hit")
    assert rows[1][hit_col].startswith("**")  # higher is better: the larger value is bold
    tex = accuracy_table(run, "tex")
    assert r"min-hFDE (m) $\downarrow$" in tex and r"Hit $\uparrow$" in tex
    csv_rows = list(csv.DictReader(io.StringIO(accuracy_table(run, "csv"))))
    assert float(csv_rows[0]["K6_min-hFDE"]) == pytest.approx(half6.value)


def test_a_name_is_registered_once():
    taken = Metric("other_fde", _half_fde, "FDE", None)
    with pytest.raises(ValueError, match="'FDE' is already registered"):
        registry.register_metric(taken)
    with pytest.raises(ValueError, match="term 'fde'"):
        registry.register_metric(Metric("fde", _half_fde, "xFDE", None))
    with pytest.raises(ValueError, match="'minFDE' is already registered"):
        registry.register_metric(Metric("other_fde", _half_fde, "minFDE", None))  # K>1's name
    assert "other_fde" not in registry.terms()
