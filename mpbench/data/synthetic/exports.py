"""`mpbench data export`: a synthetic source's scenes as the files of a real dataset.

`--format av1` (the default) writes Argoverse 1 CSVs and map files (`export`), `--format av2`
Argoverse 2 scenarios and map archives (`export_av2`). Each format holds its dataset's scene
length only, so the scenes are made for the format's task (av1: 20 + 30 steps, av2: 50 + 60)
unless `--task` asks for another, which is then a one-line error.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from mpbench.core.errors import MpbenchError
from mpbench.core.task import AV1, AV2, Task
from mpbench.data.synthetic.export import export_av1
from mpbench.data.synthetic.export_av2 import export_av2

#: format -> (the task whose scenes it holds, the export).
FORMATS = {"av1": (AV1, export_av1), "av2": (AV2, export_av2)}
DEFAULT_FORMAT = "av1"


def _steps(task: Task) -> str:
    return f"{task.t_obs} + {task.horizon} steps"


def export_scenes(spec: str, split: str, options, out: Path, fmt: str = DEFAULT_FORMAT) -> str:
    """Write the scenes of `split` of synthetic source `spec` to folder `out` in format `fmt`
    (`options.task` None: the format's own); a one-line summary. Bad arguments are one-line
    MpbenchErrors."""
    if fmt not in FORMATS:
        raise MpbenchError(f"--format {fmt!r}: give {' or '.join(FORMATS)}")
    if spec.partition(":")[0] != "synthetic":
        raise MpbenchError(f"data export {spec!r}: only synthetic[:OPTIONS] sources are exported")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise MpbenchError(f"--out {out}: is a file, not a folder")
    own, export = FORMATS[fmt]
    task = options.task or own
    if not task.same_shape(own):
        raise MpbenchError(
            f"--format {fmt} holds {_steps(own)} ({own.caption()}); --task {task.name} asks for "
            f"{_steps(task)}"
        )
    return export(spec, split, replace(options, task=task), out)
