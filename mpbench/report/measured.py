"""What a run measured, in words for captions: the task, the scored split and its kind, what the
baselines were fitted on and what each learned model's checkpoint was selected on.

Headers written before tasks and split kinds existed still render: their task is Argoverse 1's
(`RunHeader`), and their split kind is taken as mpbench's hash split for a real source and the
generated split for the synthetic world. A model without `weights` in its metadata (every model
of an older file) is not described.
"""

from __future__ import annotations

from collections import defaultdict

from mpbench.run.records import RunFile, RunHeader

SYNTHETIC = "synthetic"  #: the synthetic world's source scheme
HASH_SHARES = "80/10/10"  #: train / val / test shares of mpbench's hash split
ALL = "all"  #: the `--split` of every scene
SHORT_HASH = 12  #: characters of a content hash shown

_KIND = {
    "official": ("the source's own {split} split", "every split of the source"),
    "hash": (f"the {{split}} part of mpbench's {HASH_SHARES} hash split", "every scene (no split)"),
    "generated": ("the synthetic world's generated {split} split", "every generated split"),
}
_WEIGHTS = {"shipped": "shipped checkpoint", "checkpoint": "checkpoint given with --checkpoints"}


def split_kind(header: RunHeader) -> str:
    """The header's split kind; for older files, "hash" for a real source and "generated" for
    the synthetic world."""
    if header.split_kind:
        return header.split_kind
    return "generated" if header.data.partition(":")[0] == SYNTHETIC else "hash"


def split_text(split: str, kind: str) -> str:
    """ "the source's own test split", "the val part of mpbench's 80/10/10 hash split", ..."""
    one, every = _KIND.get(kind, ("split {split}", "every scene"))
    return every if split == ALL else one.format(split=split)


def scored_text(header: RunHeader, n: str | None = None) -> str:
    """Where the scored numbers are from: data, split and its kind, scenes and content hash."""
    scenes = f"n = {n} scenes, " if n else ""
    return (
        f"{header.data}, {split_text(header.split, split_kind(header))} "
        f"({scenes}data {header.content_hash[:SHORT_HASH]})"
    )


def fitted_text(header: RunHeader) -> str | None:
    """What the baselines that fit were fitted on; None if no model was fitted."""
    if header.train_content_hash is None:
        return None
    digest = header.train_content_hash[:SHORT_HASH]
    if header.train_data in (None, header.data):
        where = f"{split_text(header.train_split, split_kind(header))} of the same data"
    else:
        where = f"{header.train_data}, split {header.train_split}"
    return f"Baselines fitted on {where} (data {digest})"


def _weights_text(weights: dict, header: RunHeader) -> str:
    if weights.get("source") == "random":
        return "random weights (no checkpoint)"
    parts = [_WEIGHTS.get(weights.get("source"), "checkpoint")]
    if weights.get("trained_on"):
        parts.append(f"trained on {weights['trained_on']}")
    selected = weights.get("selected_on")
    if not selected:
        parts.append("selection split not recorded")
    elif selected == header.split and weights.get("trained_on") == header.data:
        parts.append(f"selected on {selected}, the split scored here")
    else:
        parts.append(f"selected on its {selected} split")
    return ", ".join(parts)


def selected_text(run: RunFile, models: list[str] | None = None) -> str | None:
    """Each learned model's weights (grouped: models with the same story share a clause), of
    `models` (default: all); None if no model records its weights."""
    groups: dict[str, list[str]] = defaultdict(list)
    for name in models if models is not None else list(run.models):
        weights = run.models.get(name, {}).get("weights")
        if isinstance(weights, dict) and weights:
            groups[_weights_text(weights, run.header)].append(name)
    if not groups:
        return None
    return "Learned models: " + "; ".join(f"{', '.join(ms)}: {t}" for t, ms in groups.items())


def maps_text(header: RunHeader) -> str:
    """The --map spec, and how many evaluated scenes had a map where known."""
    with_map = f", {header.n_with_map} with a map" if header.n_with_map is not None else ""
    return f"maps {header.map}{with_map}"


def measured_text(
    run: RunFile,
    n: str | None = None,
    models: list[str] | None = None,
    scored: str = "Scored on",
    maps: bool = False,
) -> str:
    """Sentences for a caption: the task; `scored` and where the scores are from (`n` scenes,
    and the maps if `maps`); what was fitted; how the learned ones of `models` were selected."""
    h = run.header
    where = f"{scored} {scored_text(h, n)}" + (f"; {maps_text(h)}" if maps else "")
    parts = [h.task_obj().caption(), where]
    parts += [t for t in (fitted_text(h), selected_text(run, models)) if t]
    return ". ".join(parts) + "."
