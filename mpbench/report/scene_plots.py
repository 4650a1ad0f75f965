"""PNG plots of latency over a dataset's scenes and over map size, in the style of `plots`.

- `latency_data_plot`: one panel per model, each scene's p50 against its agent count, points per
  runtime (predict and the module runtimes), log y;
- `map_size_plot`: a row per map-reading model, a heat map per measure (fvcore MACs, p50 per
  runtime) over agents x map polylines, log colour scale, each cell labelled.
"""

from __future__ import annotations

import math
from pathlib import Path

from mpbench.report.lookup import models_of, pick
from mpbench.report.plots import _figure, _save, _title
from mpbench.report.scene_tables import (
    DATA_KIND,
    MAP_MACS,
    data_runtimes,
    map_grid,
    map_measures,
    map_models,
)
from mpbench.run.records import RunFile

POINT_SIZE = 6  #: marker area of one scene, points^2
TICK_POINTS = 6  #: font size of tick labels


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
        ax.tick_params(which="both", labelsize=TICK_POINTS)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=5, loc="upper left")
    _title(fig, "Latency over the dataset's scenes", run, models, "Models of the run scored on")
    return _save(fig, path)


def _heat_map(ax, fig, values, agents: list[int], polylines: list[int], label: str) -> None:
    """One measure over the grid: rows agents, columns polylines, labelled cells."""
    import numpy as np
    from matplotlib.colors import LogNorm

    grid = np.array(values, dtype=float)
    shown = grid[np.isfinite(grid) & (grid > 0)]
    norm = LogNorm(shown.min(), shown.max()) if len(shown) and shown.max() > shown.min() else None
    image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", norm=norm)
    for (i, j), v in np.ndenumerate(grid):
        if np.isfinite(v):
            ax.text(j, i, format(v, ".3g"), ha="center", va="center", fontsize=5, color="w")
    ax.set_xticks(range(len(polylines)), [str(p) for p in polylines], fontsize=TICK_POINTS)
    ax.set_yticks(range(len(agents)), [str(n) for n in agents], fontsize=TICK_POINTS)
    ax.set(xlabel="map polylines M", ylabel="agents N", title=label)
    from matplotlib.ticker import NullFormatter

    bar = fig.colorbar(image, ax=ax, fraction=0.046)
    bar.ax.tick_params(labelsize=TICK_POINTS)
    bar.ax.yaxis.set_minor_formatter(NullFormatter())


def map_size_plot(run: RunFile, path: Path) -> Path | None:
    """Heat maps of MACs and p50 over agents x polylines per map-reading model; None if the
    run has no map-size records."""
    models = map_models(run)
    if not models:
        return None
    panels = [(m, label, metric, f) for m in models for label, metric, f in map_measures(run, m)]
    cols = max(sum(1 for p in panels if p[0] == m) for m in models)
    fig, axes = _figure(len(models), cols)
    for ax in axes.flat:
        ax.set_visible(False)
    for row, m in enumerate(models):
        agents, polylines = map_grid(run, m)
        for col, (_, label, metric, f) in enumerate(p for p in panels if p[0] == m):
            scale = 1e-6 if metric == MAP_MACS else 1.0
            values = [
                [
                    math.nan if (v := pick(run.records, m, metric, n_agents=n, n_polylines=p, **f))
                    is None else v * scale
                    for p in polylines
                ]
                for n in agents
            ]  # fmt: skip
            ax = axes[row][col]
            ax.set_visible(True)
            _heat_map(ax, fig, values, agents, polylines, f"{m}: {label}")
    _title(fig, "Cost against map size", run, models, "Models of the run scored on")
    return _save(fig, path)
