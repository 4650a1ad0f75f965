"""Checkpoint files: reading with clear errors, checking against a model, reporting.

A checkpoint is a `torch.save`d dict, read back with `weights_only=True` (no code runs on
load): "model" (registry name), "config" (the model's JSON-able config, its task under "task"),
"state_dict", and what `mpbench train` adds: "task" (`Task.to_json()`), "selected_on" (the split
that chose the epoch: "val"), "data" (source spec), "data_hash" (the train split's content
hash), "val" (the best epoch's validation metrics), "epoch", "settings" (`asdict(TrainSettings)`),
"mpbench_version", "torch_version", "history" (one row per epoch), "scenes_seen" (the digests
of the train and val scenes, `SEEN`). A JSON sidecar (`CKPT.json`) holds the same without the
weights and the digests.

Every failure is an MpbenchError naming the file: a missing file, a truncated or corrupt one
(torch's own error, first line, in brackets), a file that is not an mpbench checkpoint. Loading
weights into a model (`TorchModel.load_checkpoint`, `mpbench.models.base`) also refuses a
checkpoint of another model or config, naming both.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from mpbench.core.atomic import atomic_write_json
from mpbench.core.errors import MpbenchError, first_line

REQUIRED = ("model", "config", "state_dict")


def read_checkpoint(path: Path) -> dict:
    """The checkpoint dict at `path`, on the CPU; MpbenchError if it cannot be one."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise MpbenchError(f"checkpoint {path}: no such file")
    if path.stat().st_size == 0:
        raise MpbenchError(f"checkpoint {path}: the file is empty")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # zip, pickle and weights-only errors alike
        raise MpbenchError(
            f"checkpoint {path}: not a readable torch checkpoint, truncated or corrupt "
            f"[{first_line(e)}]"
        ) from None
    missing = [k for k in REQUIRED if not isinstance(ckpt, dict) or k not in ckpt]
    if missing:
        raise MpbenchError(
            f"checkpoint {path}: not an mpbench checkpoint (no {', '.join(missing)})"
        )
    if not isinstance(ckpt["state_dict"], dict):
        raise MpbenchError(f"checkpoint {path}: its state_dict is not a dict of tensors")
    return ckpt


def jsonable(obj):
    """Tuples as lists, as the config looks after a JSON round trip."""
    return json.loads(json.dumps(obj, default=str))


def save_with_model(model, path: Path, extra: dict) -> Path:
    """Write through the model's own `save_checkpoint(path, extra)` (its format), atomically:
    to a temporary name beside `path`, then renamed over it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        model.save_checkpoint(tmp, extra)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def sidecar_path(path: Path) -> Path:
    return Path(path).with_suffix(".json")


#: The checkpoint key of the scenes training saw: {split: (N, 16) uint8 tensor of digests}
#: (`mpbench.data.identity.pack`), for runs to refuse scoring them. Not in the sidecar.
SEEN = "scenes_seen"


def without_weights(ckpt: dict) -> dict:
    return {k: v for k, v in ckpt.items() if k not in ("state_dict", SEEN)}


def seen_scenes(path: Path) -> dict[str, list[str]]:
    """The digests of the scenes a checkpoint was trained and selected on, by split ("train",
    "val"); empty for a checkpoint that does not say (saved before they were kept)."""
    from mpbench.data.identity import unpack

    seen = read_checkpoint(path).get(SEEN)
    if not isinstance(seen, dict):
        return {}
    return {split: unpack(t.numpy()) for split, t in seen.items()}


def write_sidecar(path: Path, info: dict) -> Path:
    return atomic_write_json(sidecar_path(path), jsonable(info))


#: What the summary copies from the checkpoint where it has them: a second stage's start
#: (`--init`'s digest and kept epoch), the epochs a resumed training went on after, and the
#: code of each stretch (`mpbench.train.prepare.stretch`).
SUMMARY_KEYS = ("init", "init_epoch", "resumed_after", "trained_by")


def training_summary(ckpt: dict) -> dict | None:
    """How a checkpoint's training went, from what `mpbench train` saved with it: epochs run of
    the cap, the epoch kept, why it stopped, the selection metric on val and the mode ranking's
    top-1 there, the seconds its epochs took, and `SUMMARY_KEYS` (the code that trained it,
    its resumes, a second stage's start); None for a checkpoint saved otherwise."""
    history = ckpt.get("history")
    if not isinstance(history, list) or not history:
        return None
    settings, val = ckpt.get("settings") or {}, ckpt.get("val") or {}
    cap = settings.get("epochs")
    stopped = ckpt.get("stopped") or ("at the epoch cap" if len(history) == cap else None)
    seconds = sum(e.get("train_seconds", 0.0) + e.get("val_seconds", 0.0) for e in history)
    return {
        "epochs_run": len(history),
        "epoch_cap": cap,
        "epoch": ckpt.get("epoch"),
        "stopped": stopped,
        "select": val.get("select"),
        "val": val.get("value"),
        "mode_top1": val.get("mode_top1"),
        "seconds": round(seconds, 1),
        "threads": settings.get("num_threads"),
        "world_size": ckpt.get("world_size"),
        **{k: ckpt[k] for k in SUMMARY_KEYS if ckpt.get(k) is not None},
    }


def checkpoint_info(path: Path, data_hash: str | None = None) -> dict:
    """What a report says of a checkpoint: everything but the weights, plus "parameters" (the
    number of weights), "file_bytes" and "warnings" (e.g. trained on other data than
    `data_hash`, the content hash of the data it is evaluated with; a warning, not an error)."""
    ckpt = read_checkpoint(path)
    info = jsonable(without_weights(ckpt))
    info["path"] = str(path)
    info["file_bytes"] = Path(path).stat().st_size
    info["parameters"] = int(
        sum(t.numel() for t in ckpt["state_dict"].values() if hasattr(t, "numel"))
    )
    warnings = []
    if data_hash is not None and ckpt.get("data_hash") not in (None, data_hash):
        warnings.append(
            f"trained on {ckpt.get('data')} (hash {ckpt.get('data_hash')}), not on the data "
            f"evaluated (hash {data_hash})"
        )
    info["warnings"] = warnings
    return info
