"""The training table: how each checkpoint behind a run's learned rows was trained, from what
the run recorded of it (`weights`, with `training` from `mpbench.models.checkpoint.
training_summary`), so it renders from the run file alone, also where the checkpoints are gone.

One row per checkpoint: a model scored over several (`--checkpoints DIR` with DIR/MODEL/*.pt)
has one row per seed file, in the order scored. Rows follow the accuracy table's models; those
without a recorded training (random weights, baselines, checkpoints not written by
`mpbench train`) have none.
"""

from __future__ import annotations

from pathlib import Path

from mpbench.report.layout import Table
from mpbench.report.lookup import MISSING, fmt, models_of, raw_cell
from mpbench.report.sessions import SHORT_SHA
from mpbench.run.records import RunFile

HEADERS = [
    "Model",
    "checkpoint",
    "trained on",
    "epochs run (cap)",
    "kept",
    "stopped",
    "val selection",
    "val top-1 mode",
    "minutes (threads x processes)",
    "trained by (git)",
]


def checkpoints_of(run: RunFile, model: str) -> list[dict]:
    """The `weights` of each checkpoint `model` was scored with: one per seed file, else the
    model's own; only those with a recorded training."""
    seeds = run.details.get("accuracy", {}).get(model, {}).get("seeds")
    found = [s.get("weights") for s in seeds] if seeds else [run.models[model].get("weights")]
    return [w for w in found if isinstance(w, dict) and w.get("training")]


def _trained_by(t: dict) -> str:
    """The trainer's git revision of each stretch of a training (`trained_by`: the start, then
    each resume, from "epoch N" on), "?" for a stretch run before the checkpoint kept it; "—"
    where it keeps none."""
    if not t.get("trained_by"):
        return MISSING
    by_start = {s.get("after_epoch"): s.get("trainer") or {} for s in t["trained_by"]}
    parts = []
    for after in [0, *(t.get("resumed_after") or [])]:
        code = by_start.get(after)
        sha = "?" if not code or not code.get("git_sha") else code["git_sha"][:SHORT_SHA]
        dirty = "-dirty" if code and code.get("git_dirty") else ""
        parts.append(sha + dirty + (f" (epoch {after + 1} on)" if after else ""))
    return ", ".join(parts)


def _stopped(text: str | None) -> str:
    if not text:
        return MISSING
    return "early" if text.startswith("early") else "epoch cap"


def _row(model: str, w: dict) -> tuple[list[str], list[str]]:
    t = w["training"]
    runs = f"{t['epochs_run']} ({fmt(t.get('epoch_cap'), 'd')})"
    select = f"{t['select']} {fmt(t.get('val'), '.3f')}" if t.get("select") else MISSING
    minutes = t["seconds"] / 60.0
    procs = f"{fmt(t.get('threads'), 'd')} x {fmt(t.get('world_size') or 1, 'd')}"
    by = _trained_by(t)
    cells = [
        model,
        Path(w.get("path", "")).name or MISSING,
        str(w.get("trained_on") or MISSING),
        runs,
        fmt(t.get("epoch"), "d"),
        _stopped(t.get("stopped")),
        select,
        fmt(t.get("mode_top1"), ".2f"),
        f"{minutes:.1f} ({procs})",
        by,
    ]
    full = [
        model,
        str(w.get("path", "")),
        str(w.get("trained_on") or ""),
        str(t["epochs_run"]),
        str(t.get("epoch_cap") or ""),
        str(t.get("epoch") or ""),
        str(t.get("stopped") or ""),
        str(t.get("select") or ""),
        raw_cell(t.get("val")),
        raw_cell(t.get("mode_top1")),
        raw_cell(t["seconds"]),
        str(t.get("threads") or ""),
        str(t.get("world_size") or 1),
        str(w.get("sha1", "")),
        "" if by == MISSING else by,
    ]
    return cells, full


CSV_HEADERS = [
    "model",
    "checkpoint",
    "trained_on",
    "epochs_run",
    "epoch_cap",
    "epoch_kept",
    "stopped",
    "select",
    "val",
    "mode_top1",
    "seconds",
    "threads",
    "world_size",
    "sha1",
    "trained_by",
]


def trained_models(run: RunFile) -> list[str]:
    """The accuracy table's models with a recorded training; not their MODEL@RUNTIME rows,
    which run the same checkpoints."""
    names = models_of(run, "accuracy")
    return [m for m in names if "@" not in m and checkpoints_of(run, m)]


def has_training(run: RunFile) -> bool:
    return bool(trained_models(run))


def training_table(run: RunFile) -> Table:
    """One row per checkpoint behind the run's learned models (see the module docstring)."""
    rows, raw, notes = [], [], []
    for model in trained_models(run):
        weights = checkpoints_of(run, model)
        for w in weights:
            cells, full = _row(model, w)
            rows.append(cells)
            raw.append(full)
        if note := _stage_note(model, weights):
            notes.append(note)
    caption = (
        "How the learned models' checkpoints were trained (as recorded in each checkpoint by "
        "`mpbench train`): epochs run of the cap, the epoch kept (best on the selection split), "
        "whether training stopped early (no better selection value, smoothed where its recipe "
        "says so, within the patience) or "
        "at the cap, the selection value and the mode ranking's top-1 accuracy on that split, "
        "and the minutes the epochs took."
    )
    headers, csv_headers = HEADERS, CSV_HEADERS
    align = ["left", "left", "left"] + ["right"] * (len(HEADERS) - 4) + ["left"]
    if all(row[-1] == MISSING for row in rows):  # checkpoints written before they kept it
        headers, csv_headers, align = HEADERS[:-1], CSV_HEADERS[:-1], align[:-1]
        rows, raw = [r[:-1] for r in rows], [r[:-1] for r in raw]
    else:
        caption += " Trained by: mpbench's git revision of each stretch of the training (a "
        caption += "resumed one names each resume's)."
    return Table(caption, headers, rows, align=align, notes=notes, raw=raw,
                 csv_headers=csv_headers)  # fmt: skip


def _stage_note(model: str, weights: list[dict]) -> str | None:
    """What a reader must know of those of `model`'s checkpoints (`weights`) that are a second
    stage (`mpbench train --init`): their epochs, kept epoch and minutes are that stage's."""
    staged = [w for w in weights if w["training"].get("init")]
    if not staged:
        return None
    starts = ", ".join(
        f"{Path(w.get('path', '')).name} from {w['training']['init'][:12]} (its epoch "
        f"{fmt(w['training'].get('init_epoch'), 'd')})"
        for w in staged
    )
    return (
        f"{model}: a second stage (`mpbench train --init`) of a trained checkpoint, named by its "
        f"content digest and kept epoch: {starts}; epochs, kept and minutes above are that "
        "stage's alone"
    )
