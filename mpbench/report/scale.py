"""The scale benchmark's table and plot (`mpbench.bench.scale`): time and memory against the
number of scenes, and the issue's targets checked against the measurements."""

from __future__ import annotations

from pathlib import Path

from tabulate import tabulate

from mpbench.core.env import provenance

RUNS = ("baselines", "baselines-2w", "torch", "torch-2w")
TARGET_GB = 1.5  #: peak memory of a parse and of the baselines' run (the issue's targets)
TARGET_REOPEN_S = 1.0  #: the cached reopen of 40,000 scenes, inside the process
TARGET_INFO_S = 2.0  #: ... and the whole `mpbench data info` command
TARGET_PARSE_S = 120.0  #: the cold parse of 205,942 Argoverse 1 files
TARGET_PARSE_AT = 205_942
TARGET_REOPEN_AT = 40_000


def _median(row: dict, name: str, key=lambda m: m["seconds"]) -> float | None:
    got = sorted(key(m) for k, m in row.items() if k.startswith(f"{name}#"))
    return got[len(got) // 2] if got else None


def _s(x: float | None) -> str:
    return "-" if x is None else f"{x:,.1f}" if x >= 10 else f"{x:.2f}"


def _gb(m: dict | None) -> str:
    return "-" if m is None else f"{m['peak_process_gb']:.2f} / {m['peak_tree_gb']:.2f}"


def _rate(m: dict | None) -> str:
    return "-" if m is None or not m.get("scored") else f"{m['scored'] / m['seconds']:,.0f}"


def _reopen(row: dict) -> float | None:
    return _median(row, "reopen", lambda m: m["inner"]["seconds"] if "inner" in m else m["seconds"])


def render(rows: dict, env: dict) -> str:
    """scale.md: the store's figures, the runs', the comparison with older code, the targets."""
    store = [
        [label, f"{row.get('scenes', 0):,}", _s(row.get("export", {}).get("seconds")),
         _s(row.get("parse", {}).get("seconds")), _gb(row.get("parse")),
         f"{row.get('store_gb', float('nan')):.2f}", _s(_reopen(row)), _s(_median(row, "info"))]
        for label, row in rows.items()
    ]  # fmt: skip
    runs = [
        [label, name, f"{row[name].get('scored', 0):,}", _s(row[name]["seconds"]),
         _gb(row[name]), _rate(row[name])]
        for label, row in rows.items() for name in RUNS if name in row
    ]  # fmt: skip
    text = [
        "# Datasets of the field's size: parse, reopen, score\n",
        "Synthetic scenes exported in the Argoverse formats (`mpbench data export`); each step is "
        "a command of its own, measured from outside it. Times are wall seconds. Memory is "
        "**the peak of the largest process (VmHWM) / of the whole process tree** (workers "
        "included; the sum of each process's proportional set size, so a page processes share "
        "counts once), in GB.\n",
        "## Parsing and reopening\n",
        "`parse`: `mpbench data info` on a cold cache (the files parsed into the store). "
        "`reopen`: the cached store opened inside a process (median of 3). `info`: the whole "
        "`mpbench data info` command on the warm cache (median of 3).\n",
        tabulate(
            store,
            headers=[
                "dataset",
                "scenes",
                "export s",
                "parse s",
                "parse GB",
                "store GB",
                "reopen s",
                "info s",
            ],
            tablefmt="github",
            disable_numparse=True,
        ),
        "",
        "## Scoring runs\n",
        "`mpbench run --suite accuracy`: constant velocity + nearest neighbour (`baselines`, the "
        "bank fitted on the train split) and lstm_mhsa (`torch`), in one process and in 2 "
        "worker processes (`-2w`). scenes/s: scenes scored per second of the whole command "
        "(loading, fitting and scoring).\n",
        tabulate(
            runs,
            headers=["dataset", "run", "scenes scored", "s", "GB", "scenes/s"],
            tablefmt="github",
            disable_numparse=True,
        ),
        "",
        *_reference(rows),
        *_targets(rows),
        "",
        provenance(env),
    ]
    return "\n".join(text) + "\n"


def _reference(rows: dict) -> list[str]:
    ref = [(k, r) for k, r in rows.items() if "reference" in r and "baselines" in r]
    if not ref:
        return []
    body = [
        [k, _s(r["reference"]["seconds"]), _gb(r["reference"]), _rate(r["reference"]),
         _s(r["baselines"]["seconds"]), _gb(r["baselines"]), _rate(r["baselines"])]
        for k, r in ref
    ]  # fmt: skip
    tree = next(r["reference"].get("tree", "") for _, r in ref)
    head = [
        "dataset",
        "before s",
        "before GB",
        "before scenes/s",
        "now s",
        "now GB",
        "now scenes/s",
    ]
    return [
        f"## The baselines' run before (the code at `{tree}`) and now\n",
        tabulate(body, headers=head, tablefmt="github", disable_numparse=True),
        "",
    ]


def _targets(rows: dict) -> list[str]:
    checks = []
    for label, row in rows.items():
        for step in ("parse", "baselines", "baselines-2w"):
            if step in row:
                gb = row[step]["peak_tree_gb"]
                what = f"{label} {step} peak (tree) <= {TARGET_GB} GB"
                checks.append((what, f"{gb:.2f}", gb <= TARGET_GB))
        if row.get("scenes") == TARGET_REOPEN_AT:
            r, i = _reopen(row), _median(row, "info")
            if r is not None:
                what = f"{label} reopen in-process <= {TARGET_REOPEN_S} s"
                checks.append((what, _s(r), r <= TARGET_REOPEN_S))
            if i is not None:
                checks.append(
                    (f"{label} data info <= {TARGET_INFO_S} s", _s(i), i <= TARGET_INFO_S)
                )
        if row.get("scenes") == TARGET_PARSE_AT and "parse" in row:
            p = row["parse"]["seconds"]
            what = f"{label} cold parse <= {TARGET_PARSE_S:.0f} s"
            checks.append((what, _s(p), p <= TARGET_PARSE_S))
    if not checks:
        return []
    body = [[what, got, "met" if ok else "**missed**"] for what, got, ok in checks]
    head = ["target", "measured", ""]
    return ["## Targets\n", tabulate(body, headers=head, tablefmt="github")]


def scale_plot(rows: dict, path: Path) -> None:
    """Time (left) and peak process-tree memory (right) against scenes, log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mpbench.core.atomic import atomic_write

    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(11, 4.2))
    for fmt, marker in (("av1", "o"), ("av2", "s")):
        mine = sorted(
            ((r["scenes"], r) for k, r in rows.items() if k.startswith(fmt) and "scenes" in r),
            key=lambda x: x[0],
        )
        if not mine:
            continue
        for step in ("parse", "baselines", "torch"):
            pts = [(n, r[step]) for n, r in mine if step in r]
            if pts:
                ns, ms = [n for n, _ in pts], [m for _, m in pts]
                style = dict(marker=marker, label=f"{fmt} {step}")
                ax_t.plot(ns, [m["seconds"] for m in ms], **style)
                ax_m.plot(ns, [m["peak_tree_gb"] for m in ms], **style)
        reopen = [(n, _reopen(r)) for n, r in mine if _reopen(r) is not None]
        if reopen:
            ns, ss = [n for n, _ in reopen], [s for _, s in reopen]
            ax_t.plot(ns, ss, marker=marker, ls="--", label=f"{fmt} reopen (in-process)")
    ax_m.axhline(TARGET_GB, color="grey", ls=":", label=f"{TARGET_GB} GB target")
    for ax, what in ((ax_t, "wall seconds"), (ax_m, "peak memory, process tree (GB)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("scenes in the dataset")
        ax.set_ylabel(what)
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # empty while the first dataset is measured
            ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=120))
    plt.close(fig)
