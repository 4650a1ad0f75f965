"""`mpbench profile`: one model's MACs per module and per op at several agent counts, with each
counter's coverage (and, off the CPU, its latency per agent count)."""

from __future__ import annotations

import argparse

from mpbench.cli.options import (
    add_device_option,
    add_import_option,
    add_task_option,
    device_of,
    task_of,
)
from mpbench.core.errors import MpbenchError

DESCRIPTION = (
    "The breakdown behind the complexity suite: MACs per module and per op for "
    "one scene of N agents, the totals of every counter (fvcore, FlopCounterMode, thop, "
    "analytic; corrected and raw) with the ops each had no rule for."
)


def add_arguments(sub) -> None:
    prof = sub.add_parser(
        "profile",
        help="one model's MACs per module and per op at several agent counts, with coverage",
        description=DESCRIPTION,
    )
    prof.add_argument("model", metavar="MODEL", help="a registered torch model")
    prof.add_argument(
        "--agents", type=int, nargs="+", default=[1, 8, 32], metavar="N", help="default 1 8 32"
    )
    add_task_option(prof)
    add_import_option(prof)
    add_device_option(prof, "the module is also timed per N (not on cpu: the suites time there)")
    prof.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from mpbench.models.registry import import_models
    from mpbench.profile.counting.table import profile_table

    device = device_of(args)
    import_models(args.imports)
    if any(n < 1 for n in args.agents):
        raise MpbenchError(f"--agents {args.agents}: agent counts must be at least 1")
    print(profile_table(args.model, args.agents, task=task_of(args)), end="")
    if device.type != "cpu":
        from mpbench.profile.device_profile import device_latency_text

        print(device_latency_text(args.model, args.agents, device, task=task_of(args)), end="")
    return 0
