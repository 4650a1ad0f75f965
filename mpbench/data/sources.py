"""Data sources by scheme: `av1:PATH`, `av2:PATH`, `synthetic[:OPTIONS]`; each yields Scenes.

Nothing outside a source's own module knows its file format. A source is a function
`load(arg, options) -> LoadResult`, registered under its scheme; its scenes are split by
`splits.split_of`. A source with splits of its own (the synthetic world generates each split from
its own seed) registers with `own_splits=True` and is called as `load(arg, options, split)`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from mpbench.data.bulk import LoadOptions, LoadResult
from mpbench.data.splits import check_split, select_split
from mpbench.errors import MpbenchError

Loader = Callable[[str, LoadOptions], LoadResult]

_SOURCES: dict[str, Loader] = {}
_OWN_SPLITS: set[str] = set()
#: Built-in sources, imported on first use so that `mpbench --help` stays fast.
_BUILTIN = {
    "av1": "mpbench.data.av1",
    "av2": "mpbench.data.av2",
    "synthetic": "mpbench.data.synthetic.source",
}
_USAGE = {"av1": "av1:PATH", "av2": "av2:PATH", "synthetic": "synthetic[:OPTIONS]"}


def register_source(
    scheme: str, usage: str | None = None, own_splits: bool = False
) -> Callable[[Loader], Loader]:
    def add(fn: Loader) -> Loader:
        if scheme in _SOURCES and _SOURCES[scheme] is not fn:
            raise ValueError(f"data source {scheme!r} is already registered")
        _SOURCES[scheme] = fn
        if own_splits:
            _OWN_SPLITS.add(scheme)
        _USAGE.setdefault(scheme, usage or f"{scheme}:ARG")
        return fn

    return add


def known_sources() -> list[str]:
    return sorted(set(_BUILTIN) | set(_SOURCES))


def _loader(scheme: str, spec: str) -> Loader:
    if scheme not in _SOURCES and scheme in _BUILTIN:
        importlib.import_module(_BUILTIN[scheme])
    if scheme not in _SOURCES:
        usage = ", ".join(_USAGE.get(s, s) for s in known_sources())
        raise MpbenchError(f"data source {spec!r}: unknown scheme {scheme!r} (known: {usage})")
    return _SOURCES[scheme]


def load_source(spec: str, split: str = "all", options: LoadOptions | None = None) -> LoadResult:
    """Load the scenes of a source spec such as `av1:/data/train.tar.gz`, then select a split."""
    check_split(split)
    scheme, _, arg = spec.partition(":")
    loader = _loader(scheme, spec)
    if scheme in _USAGE and _USAGE[scheme].endswith("PATH") and not arg:
        raise MpbenchError(f"data source {spec!r}: give a path, as in {_USAGE[scheme]}")
    if scheme in _OWN_SPLITS:
        return loader(arg, options or LoadOptions(), split)
    result = loader(arg, options or LoadOptions())
    result.scenes = select_split(result.scenes, split)
    return result
