"""`mpbench cache list` and `mpbench cache prune`: the stores of parsed scenes in the cache
folder, listed or removed."""

from __future__ import annotations

import argparse
from pathlib import Path

from mpbench.cli.options import add_cache_dir_option

LIST_DESCRIPTION = (
    "Lists the stores of parsed scenes (one per source and split loaded), most "
    "recently used first, with packs of the previous format and unfinished stores; nothing "
    "evicts them but `mpbench cache prune`."
)

PRUNE_DESCRIPTION = (
    "Removes the stores not used for longer than --older-than, then the least "
    "recently used until the rest fit in --max-size; a store removed is parsed again when "
    "next loaded. Manifests and map caches are kept."
)


def add_arguments(sub) -> None:
    cache = sub.add_parser(
        "cache", help="list or prune the stores of parsed scenes in the cache folder"
    ).add_subparsers(dest="cache_command", required=True, metavar="SUBCOMMAND")
    ls = cache.add_parser(
        "list",
        help="each store with its source, size, scenes, creation and last use",
        description=LIST_DESCRIPTION,
    )
    add_cache_dir_option(ls)
    ls.set_defaults(func=main_list)
    pr = cache.add_parser(
        "prune",
        help="remove stores unused for a while, or the least recently used beyond a size",
        description=PRUNE_DESCRIPTION,
    )
    pr.add_argument(
        "--older-than", metavar="D", help="a duration: 30d, 12h, 2w, 90m or a number of days"
    )
    pr.add_argument("--max-size", type=float, metavar="GB", help="keep at most this many GB")
    pr.add_argument("--dry-run", action="store_true", help="say what would go; remove nothing")
    add_cache_dir_option(pr)
    pr.set_defaults(func=main_prune)


def _cache_root(args: argparse.Namespace) -> Path:
    from mpbench.core.cache_keys import default_cache_dir

    return args.cache_dir or default_cache_dir()


def main_list(args: argparse.Namespace) -> int:
    from mpbench.data.housekeeping import render_list

    print(render_list(_cache_root(args)))
    return 0


def main_prune(args: argparse.Namespace) -> int:
    from mpbench.data.housekeeping import prune

    print(prune(_cache_root(args), args.older_than, args.max_size, args.dry_run))
    return 0
