"""PNG plots from run records: latency against agent count, and accuracy against FLOPs.

- `latency_plot`: one panel per model, log-log, p50 against N per runtime and thread count with
  a band up to p90, and the compute floor (FLOPs / GEMM peak) dashed where the model has FLOPs;
- `pareto_plot`: ADE (K=1, every model) and minFDE (at each K > 1 of the run, K=6 by
  default, models of as many modes) against GFLOPs at the table's agent count, log x, the Pareto
  front (no other model both cheaper and more accurate) joined. Only measured models: published
  rows are on other data and are never drawn beside them.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

from mpbench.core.atomic import atomic_write
from mpbench.report.lookup import models_of, pick, runtime_settings, table_agents
from mpbench.report.measured import measured_text
from mpbench.run.records import RunFile

DPI = 120
PANEL_INCHES = (3.4, 2.8)
TITLE_POINTS = 8  #: font size of the title's account of what was measured
CHARS_PER_INCH = 17  #: characters of that account per inch of figure width, when wrapped


def _figure(rows: int, cols: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w, h = PANEL_INCHES
    return plt.subplots(rows, cols, figsize=(w * cols, h * rows), squeeze=False)


def title(head: str, run: RunFile, models: list[str], scored: str, inches: float) -> str:
    """`head`, then what the run measured (task, split, fit, weights), wrapped to a figure
    `inches` wide."""
    width = max(40, int(inches * CHARS_PER_INCH))
    return f"{head}\n" + textwrap.fill(measured_text(run, models=models, scored=scored), width)


def _title(fig, head: str, run: RunFile, models: list[str], scored: str) -> None:
    fig.suptitle(title(head, run, models, scored, fig.get_size_inches()[0]), fontsize=TITLE_POINTS)


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out = atomic_write(Path(path), lambda f: fig.savefig(f, format="png", dpi=DPI))
    plt.close(fig)
    return out


def latency_plot(run: RunFile, path: Path) -> Path | None:
    """Latency against N per model (panels) and runtime (lines: a colour per runtime, solid at
    1 thread, dashed at more); None if nothing was timed."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    recs = [r for r in run.records if r.kind == "latency" and r.batch in (1, None)]
    timed = [r for r in recs if r.metric == "latency_p50_ms" and r.n_agents is not None]
    models = models_of(run, "latency")
    if not models:
        return None
    cols = min(4, len(models))
    fig, axes = _figure(math.ceil(len(models) / cols), cols)
    for ax in axes.flat[len(models) :]:
        ax.set_visible(False)
    settings = runtime_settings(run)
    runtimes = list(dict.fromkeys(r for r, _ in settings))
    colours = plt.get_cmap("tab10")
    for ax, m in zip(axes.flat, models, strict=False):
        for runtime, threads in settings:
            f = dict(runtime=runtime, threads=threads)
            ns = sorted(
                {r.n_agents for r in timed if (r.model, r.runtime, r.threads) == (m, *f.values())}
            )
            pts = [
                (n, pick(recs, m, "latency_p50_ms", n_agents=n, **f),
                 pick(recs, m, "latency_p90_ms", n_agents=n, **f))
                for n in ns
            ]  # fmt: skip
            pts = [p for p in pts if p[1] is not None]
            if not pts:
                continue
            x, p50, p90 = zip(*((n, a, a if b is None else b) for n, a, b in pts), strict=True)
            eager = any(pick(recs, m, "latency_fell_back", n_agents=n, **f) for n in x)
            (line,) = ax.plot(
                x, p50, marker=".",
                label=f"{runtime}{' (fell back to eager)' if eager else ''}, {threads} thr",
                color=colours(runtimes.index(runtime) % colours.N),
                linestyle="-" if threads == 1 else "--",
            )  # fmt: skip
            ax.fill_between(x, p50, p90, color=line.get_color(), alpha=0.2, linewidth=0)
        ns = sorted({r.n_agents for r in timed if r.model == m})
        floor = [(n, pick(recs, m, "floor_ms", n_agents=n, threads=1)) for n in ns]
        floor = [p for p in floor if p[1]]
        if floor:
            ax.plot(*zip(*floor, strict=True), "k--", linewidth=0.8, label="compute floor")
        ax.set(xscale="log", yscale="log", title=m, xlabel="agents N", ylabel="ms per scene")
        low, high = ax.get_ylim()
        if high > 10 * low:  # a decade or more: major labels suffice
            ax.yaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=5, loc="upper left")
    _title(fig, "Latency against agents", run, models, "Models of the run scored on")
    return _save(fig, path)


def pareto_front(points: list[tuple[str, float, float]]) -> list[tuple[str, float, float]]:
    """The (name, cost, error) points no other point beats on both, by increasing cost."""
    front, best = [], math.inf
    for p in sorted(points, key=lambda p: (p[1], p[2])):
        if p[2] < best:
            front.append(p)
            best = p[2]
    return front


def pareto_panels(ks) -> list[tuple[str, int, str]]:
    """The panels of the Pareto plot, (record metric, k, axis label): ADE at K=1 (every
    model) and minFDE at each K > 1 of the run (`--k`; K=6 by default)."""
    return [("ADE", 1, "ADE, K=1 (m)")] + [("minFDE", k, f"minFDE, K={k} (m)") for k in ks if k > 1]


def pareto_plot(run: RunFile, path: Path) -> Path | None:
    """Error against GFLOPs at the table's agent count, one panel per `pareto_panels` entry (a
    model appears where it has both); None if no model has both for any panel."""
    from matplotlib.ticker import NullFormatter

    n = table_agents(run)
    panels = []
    for metric, k, label in pareto_panels(run.header.task_obj().ks):
        pts = []
        for m in models_of(run, "complexity"):
            macs = pick(run.records, m, "macs", counter="fvcore", n_agents=n)
            err = pick(run.records, m, metric, kind="accuracy", k=k)
            if macs and err is not None:
                pts.append((m, 2 * macs / 1e9, err))
        if pts:
            panels.append((label, pts))
    if not panels:
        return None
    fig, axes = _figure(1, len(panels))
    fig.set_size_inches(5.2 * len(panels), 4.2)
    for ax, (label, pts) in zip(axes.flat, panels, strict=True):
        front = pareto_front(pts)
        ax.scatter([p[1] for p in pts], [p[2] for p in pts], color="tab:blue", zorder=3)
        ax.plot([p[1] for p in front], [p[2] for p in front], "r-", label="Pareto front")
        for name, x, y in pts:
            ax.annotate(name, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7)
        ax.set(xscale="log", xlabel=f"GFLOPs, one scene of {n} agents (2 x MACs)", ylabel=label)
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    shown = list(dict.fromkeys(p[0] for _, pts in panels for p in pts))
    _title(fig, "Accuracy against compute", run, shown, "Scored on")
    return _save(fig, path)
