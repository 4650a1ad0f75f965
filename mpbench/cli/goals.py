"""`mpbench goals`: the map-based goal points of every scene's focal agent, and how near the
true end point they come."""

from __future__ import annotations

import argparse
from pathlib import Path

from mpbench.cli.options import add_load_options, add_map_option, load_options_of
from mpbench.core.errors import MpbenchError

DESCRIPTION = (
    "Goal points (paper, Map-based Features) for the focal agent of every scene "
    "of SOURCE: mean and median distance from its true position at 3 s to the nearest goal "
    "point, the share within 2 m, and the fallbacks used; --png draws a few scenes."
)


def add_arguments(sub) -> None:
    goals = sub.add_parser(
        "goals",
        help="the map-based goal points: distance from the true end point to the nearest one",
        description=DESCRIPTION,
    )
    goals.add_argument("source", metavar="SOURCE")
    add_map_option(goals)
    goals.add_argument("--png", type=Path, metavar="FILE", help="draw a few scenes to FILE")
    goals.add_argument("--n-goals", type=int, metavar="N", help="goal points (default 32)")
    goals.add_argument("--forgetting", type=float, metavar="L", help="λ in (0, 1) (default 0.8)")
    goals.add_argument(
        "--accel",
        type=float,
        metavar="A",
        help="the circle's radius is H*v + A*H²/2 (m/s²; default 2; 0 is the paper's H*v)",
    )
    add_load_options(goals)
    goals.set_defaults(split="val", func=main)


def main(args: argparse.Namespace) -> int:
    from mpbench.models.goals import GoalSettings
    from mpbench.report.goals import run_goals

    given = {"n_goals": args.n_goals, "forgetting": args.forgetting, "accel_mps2": args.accel}
    try:
        settings = GoalSettings(**{k: v for k, v in given.items() if v is not None})
    except ValueError as e:
        raise MpbenchError(f"--n-goals / --forgetting / --accel: {e}") from None
    out = run_goals(args.source, args.map, args.split, args.png, settings, load_options_of(args))
    print(out, end="")
    return 0
