"""PNG plots of latency over a dataset's scenes and over map size, in the style of `plots`.

- `latency_data_plot`: one panel per model, each scene's p50 against its agent count, points per
  runtime (predict and the module runtimes), log y.
"""

from __future__ import annotations

import math
from pathlib import Path

from mpbench.records import RunFile
from mpbench.report.lookup import models_of
from mpbench.report.plots import _figure, _save, _title
from mpbench.report.scene_tables import DATA_KIND, data_runtimes

POINT_SIZE = 6  #: marker area of one scene, points^2


def latency_data_plot(run: RunFile, path: Path) -> Path | None:
    """Each sampled scene's p50 against its agents, per model (panels) and runtime (colours);
    None if the run has no latency-data records."""
    scenes = [r for r in run.records if r.kind == DATA_KIND and r.scene_id is not None]
    models = models_of(run, DATA_KIND)
    if not scenes or not models:
        return None
    cols = min(4, len(models))
    fig, axes = _figure(math.ceil(len(models) / cols), cols)
    for ax in axes.flat[len(models) :]:
        ax.set_visible(False)
    for ax, m in zip(axes.flat, models, strict=False):
        for runtime in data_runtimes(run):
            pts = [(r.n_agents, r.value) for r in scenes if (r.model, r.runtime) == (m, runtime)]
            if pts:
                x, y = zip(*pts, strict=True)
                ax.scatter(x, y, s=POINT_SIZE, alpha=0.6, label=runtime)
        ax.set(yscale="log", title=m, xlabel="agents in the scene", ylabel="ms per scene (p50)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=5, loc="upper left")
    _title(fig, "Latency over the dataset's scenes", run, models, "Models of the run scored on")
    return _save(fig, path)
