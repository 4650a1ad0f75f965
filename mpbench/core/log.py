"""Messages for the user while work runs: one line on stderr, beside any progress bar."""

from __future__ import annotations

import sys
from collections.abc import Sequence

SHOW_IDS = 5  #: scene ids a message lists before "and N more"


def say(msg: str) -> None:
    """Print `mpbench: msg` on stderr without breaking a tqdm progress bar."""
    from tqdm import tqdm

    tqdm.write(f"mpbench: {msg}", file=sys.stderr)


def show_ids(ids: Sequence[str]) -> str:
    """The first SHOW_IDS ids, comma separated, then how many more."""
    ids = list(ids)
    more = f" and {len(ids) - SHOW_IDS} more" if len(ids) > SHOW_IDS else ""
    return ", ".join(ids[:SHOW_IDS]) + more
