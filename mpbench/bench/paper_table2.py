"""The paper's Table 2, measured: `results/paper-table2/`.

    python -m mpbench.bench.paper_table2 --out results/paper-table2 [--no-latency] [--quick]

runs `mpbench run`'s complexity and latency suites (`mpbench.run.suites.run_suites`) on every
system of the paper's Table 2 (`mpbench.report.table2.SYSTEMS`: the five reference
architectures, the paper's four models and the authors' own Set Transformer configuration,
VectorNet) at the scene size of the table, `PAPER_SCENE_AGENTS` agents, into `--out`, then
writes beside its `run.json` the usual tables
(`efficiency.md`, `latency.md`, `map_size.md`, `paper-check.md`, now with the table re-ranked by
measured cost) and `table2.md` / `.tex` / `.csv` (the table itself and its agent sweep), each
with the command and environment. MACs are counted over the agent sweep; latency is timed at the
table's scene size (`CostSettings.latency_agents`: timing ten systems, some of 26 GFLOPs a
call, on six runtimes at eleven agent counts would take most of a day on two cores), and the map
readers over the map-size grid. `--no-latency` runs the complexity suite only (parameters and
MACs, deterministic); `--quick` takes CI-sized timing repetitions (numbers for checking the
pipeline, not for quoting). A folder already holding a run resumes it.

The scene size: none of the published figures states one. N = 33 agents is the median agent
count of an Argoverse 1 scene (the real sample's, `mpbench data info`), the data every row of
the table was measured on; the agent sweep (1 to 512) and, for the map readers, the map-size
grid are in the same run.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from mpbench.core.errors import MpbenchError

#: The agents of the table's scene (see the module docstring).
PAPER_SCENE_AGENTS = 33


def run_table2(
    out: Path,
    latency: bool = True,
    quick: bool = False,
    runtimes: list[str] | None = None,
    data: str = "synthetic",
    models: list[str] | None = None,
    redo: list[str] | None = None,
):
    """Measure the table (`models`: some of its models; None: all; `redo`: patterns measured
    again though `out` has them) into `out` and write its files; returns the RunFile."""
    from mpbench.profile.settings import CostSettings
    from mpbench.report.outputs import write_outputs, write_table2
    from mpbench.report.table2 import table2_models
    from mpbench.run.suites import run_suites

    cost = replace(
        CostSettings.of(quick, runtimes=runtimes),
        table_agents=PAPER_SCENE_AGENTS,
        latency_agents=(PAPER_SCENE_AGENTS,),
    )
    suites = ("complexity", "latency") if latency else ("complexity",)
    run = run_suites(
        models or table2_models(),
        suites,
        data=data,
        out=out,
        cost=cost,
        runtimes=runtimes,
        quick=quick,
        redo=redo or (),
    )
    write_outputs(run)
    write_table2(run)
    return run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mpbench.bench.paper_table2")
    ap.add_argument("--out", type=Path, required=True, help="the run folder")
    ap.add_argument("--no-latency", action="store_true", help="parameters and MACs only")
    ap.add_argument("--quick", action="store_true", help="CI-sized timing repetitions")
    ap.add_argument("--runtime", action="append", metavar="NAME", help="repeatable; default all")
    ap.add_argument("--data", default="synthetic", metavar="SOURCE", help="the run's source")
    ap.add_argument(
        "--redo", action="append", metavar="PATTERN", help="measure again (`mpbench run --redo`)"
    )
    args = ap.parse_args(argv)
    try:
        run = run_table2(
            args.out, not args.no_latency, args.quick, args.runtime, args.data, redo=args.redo
        )
    except MpbenchError as e:
        print(f"mpbench: {e}", file=sys.stderr)
        return 2
    print((args.out / "table2.md").read_text(), end="")
    return 1 if run.errors else 0


if __name__ == "__main__":
    sys.exit(main())
