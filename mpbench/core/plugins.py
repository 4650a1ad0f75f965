"""Plug-ins by entry point: installed packages add models, runtimes and data sources to mpbench
by naming a module in one of `GROUPS` (in their `pyproject.toml`, e.g.
`[project.entry-points."mpbench.models"] mymodel = "mypkg.model"`); importing that module
registers what it defines (`@register_model`, `@register_runtime`, `@register_source`).
"""

from __future__ import annotations

from importlib import metadata

from mpbench.core.errors import MpbenchError

#: The entry-point groups mpbench reads, each by its registry.
MODELS, RUNTIMES, SOURCES = "mpbench.models", "mpbench.runtimes", "mpbench.sources"
GROUPS = (MODELS, RUNTIMES, SOURCES)


def load_entry_points(group: str) -> list[str]:
    """Load every entry point of `group` (importing its module is what registers it); the
    names loaded. A plug-in that fails to load is a one-line MpbenchError naming it, so that a
    broken package is said, not silently missing."""
    if group not in GROUPS:
        raise ValueError(f"unknown entry-point group {group!r} (known: {', '.join(GROUPS)})")
    loaded = []
    for ep in metadata.entry_points(group=group):
        try:
            ep.load()
        except Exception as e:
            where = f"entry point {ep.name!r} ({ep.value}) of group {group}"
            raise MpbenchError(f"{where}: {e}") from None
        loaded.append(ep.name)
    return loaded
