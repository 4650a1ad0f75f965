"""Scoring a split a chunk of scenes at a time: per-scene terms, joined, then the records.

`chunk_terms` turns one chunk's predictions into its per-scene terms (`mpbench.eval.metrics.Scores`
at each K the prediction has modes for, each scene's breakdown groups, whether its most
probable mode is its best, whether it had a map, whether its probabilities were renormalised);
`Terms.concat` joins chunks in scene order and `mpbench.run.scored.terms_records` makes the
records of the accuracy suite. Scenes whose probabilities sum off 1 by more than
`PROBABILITY_SUM_TOL` are scored renormalised, never silently: their count is a record
(RENORMALISED, k null, read by the accuracy table's caption) and `renormalised_note` says it
on stderr, in `run` and `score`.

The terms are a few numbers per scene and a chunk's maps and predictions are dropped once it is
scored, so a split of 200,000 scenes scores in bounded memory; and because every term is
computed per scene and every mean is taken over the joined arrays in scene order, scoring in
chunks - in one process, in worker processes or in torchrun ranks (`mpbench.run.shards`) - gives
exactly the records of scoring the split at once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mpbench.core.contract import PROBABILITY_SUM_TOL, Prediction, focal_truth, off_one
from mpbench.core.log import show_ids
from mpbench.core.scene import Scene
from mpbench.core.task import Task
from mpbench.data.evalset import maps_of
from mpbench.eval.metrics import MetricSettings, Scores

#: The record of how many scored scenes had their probabilities renormalised (`off_one`).
RENORMALISED = "renormalised_scenes"


@dataclass
class Terms:
    """Per-scene terms of scored scenes, in scene order.

    scores: K -> per-scene Scores; groups: per scene, its (class, agents) breakdown groups;
    top1: (S,) bool, whether the most probable mode is the best one (None for one mode);
    with_map: scenes that had a map; renormalised: (S,) bool, whether the scene's probabilities
    sum off 1 by more than PROBABILITY_SUM_TOL (the metrics renormalised them).
    """

    scores: dict[int, Scores]
    groups: list[tuple[str, str]]
    top1: np.ndarray | None
    with_map: int
    renormalised: np.ndarray

    def __len__(self) -> int:
        return len(self.groups)

    @classmethod
    def concat(cls, parts: Sequence[Terms]) -> Terms:
        """Consecutive chunks' terms as one (the same Ks and modes)."""
        if len({tuple(p.scores) for p in parts}) != 1:
            raise ValueError("cannot join the terms of predictions with different modes")
        tops = [p.top1 for p in parts]
        return cls(
            scores={k: Scores.concat([p.scores[k] for p in parts]) for k in parts[0].scores},
            groups=[g for p in parts for g in p.groups],
            top1=None if tops[0] is None else np.concatenate(tops),
            with_map=sum(p.with_map for p in parts),
            renormalised=np.concatenate([p.renormalised for p in parts]),
        )


def chunk_terms(
    pred: Prediction, scenes: Sequence[Scene], maps, task: Task, settings: MetricSettings
) -> Terms:
    """The terms of one chunk: `pred` for `scenes` (in order), scored on `task` against the
    focal agents' futures, DAC on the maps `maps` gives them (None: none)."""
    from mpbench.eval.breakdown import scene_groups
    from mpbench.eval.metrics import mode_hits, score

    truth = focal_truth(scenes, task.horizon)
    scene_maps = maps_of(scenes, maps)
    t, p = pred.trajectories, pred.probabilities
    modes = t.shape[1]
    return Terms(
        scores={k: score(t, p, truth, k, settings, scene_maps) for k in task.ks_for(modes)},
        groups=scene_groups(scenes, task.horizon),
        top1=mode_hits(t, p, truth) if modes > 1 else None,
        with_map=0 if scene_maps is None else sum(m is not None for m in scene_maps),
        renormalised=off_one(p),
    )


def renormalised_note(name: str, terms: Terms, scene_ids) -> str | None:
    """One line saying how many of the scored scenes (`scene_ids`, in the terms' order) had
    their probabilities renormalised, and the first ones; None if none had."""
    bad = np.flatnonzero(terms.renormalised)
    if not len(bad):
        return None
    ids = [str(scene_ids[i]) for i in bad]
    return (
        f"{name}: the probabilities of {len(bad)} of {len(terms)} scenes do not sum to 1 (off by "
        f"more than {PROBABILITY_SUM_TOL:g}), scored renormalised: {show_ids(ids)}"
    )
