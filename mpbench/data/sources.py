"""Data sources by scheme: `av1:PATH`, `av2:PATH`, `synthetic[:OPTIONS]`; each yields Scenes.

Nothing outside a source's own module knows its file format. A source is a function
`load(arg, options) -> LoadResult`, registered under its scheme. A path source laid out in the
dataset's own split folders is read folder by folder (`splits.official_layout`); any other is
split by `splits.split_of`. A source with splits of its own (the synthetic world generates each
split from its own seed) registers with `own_splits=True` and is called as
`load(arg, options, split)`. `LoadResult.split_kind` says which of the three chose the split.

A new source is a module that calls `@register_source`: built in, listed in `_BUILTIN`; from an
installed package, named in the `mpbench.sources` entry-point group (`mpbench.core.plugins`),
loaded the first time a scheme is not known.
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from pathlib import Path

from mpbench.core.errors import MpbenchError
from mpbench.core.plugins import SOURCES, load_entry_points
from mpbench.data.bulk import LoadOptions, LoadResult
from mpbench.data.dataset import concat
from mpbench.data.splits import (
    ALL,
    GENERATED,
    HASH,
    OFFICIAL,
    SPLITS,
    OfficialLayout,
    check_split,
    official_layout,
    select_split,
)

Loader = Callable[[str, LoadOptions], LoadResult]

_SOURCES: dict[str, Loader] = {}
_OWN_SPLITS: set[str] = set()
_plugins_loaded = False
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


def _load_plugins() -> None:
    """Register the sources of installed packages (entry-point group `mpbench.sources`), once."""
    global _plugins_loaded
    if not _plugins_loaded:
        _plugins_loaded = True
        load_entry_points(SOURCES)


def known_sources() -> list[str]:
    """Every scheme: the built-in ones and those of installed plug-ins."""
    _load_plugins()
    return sorted(set(_BUILTIN) | set(_SOURCES))


def _loader(scheme: str, spec: str) -> Loader:
    if scheme not in _SOURCES and scheme in _BUILTIN:
        importlib.import_module(_BUILTIN[scheme])
    if scheme not in _SOURCES:
        _load_plugins()
    if scheme not in _SOURCES:
        usage = ", ".join(_USAGE.get(s, s) for s in known_sources())
        raise MpbenchError(f"data source {spec!r}: unknown scheme {scheme!r} (known: {usage})")
    return _SOURCES[scheme]


def canonical_spec(spec: str) -> str:
    """`spec` with its path resolved (symlinks followed, `./` and a trailing slash gone), so
    that two spellings of one file or folder compare equal; a spec that names no existing path
    (synthetic options, say) is kept as it is."""
    scheme, sep, arg = spec.partition(":")
    if not sep or not arg or not Path(arg).exists():
        return spec
    return f"{scheme}:{Path(arg).resolve()}"


def load_source(spec: str, split: str = "all", options: LoadOptions | None = None) -> LoadResult:
    """Load the scenes of a source spec such as `av1:/data/train.tar.gz`, then select a split."""
    check_split(split)
    scheme, _, arg = spec.partition(":")
    loader = _loader(scheme, spec)
    if scheme in _USAGE and _USAGE[scheme].endswith("PATH") and not arg:
        raise MpbenchError(f"data source {spec!r}: give a path, as in {_USAGE[scheme]}")
    options = options or LoadOptions()
    if scheme in _OWN_SPLITS:
        result = loader(arg, options, split)
        result.split_kind = GENERATED
        return result
    layout = official_layout(Path(arg)) if arg else None
    if layout is not None:
        return _load_official(spec, scheme, layout, split, loader, options)
    result = loader(arg, options)
    result.scenes = select_split(result.scenes, split)
    result.split_kind = HASH
    return result


def _load_official(
    spec: str, scheme: str, layout: OfficialLayout, split: str, loader: Loader, options
) -> LoadResult:
    """The scenes of `split` from a source's own split folders."""
    if layout.own is not None:
        if split not in (ALL, layout.own):
            raise MpbenchError(
                f"{spec}: this folder is the official {layout.own} split, so --split {split} has "
                f"no scenes in it (use --split {layout.own} or all)"
            )
        result = loader(str(layout.path), options)
    elif split == ALL:
        parts = [
            (sp, loader(str(layout.folders[sp]), options)) for sp in SPLITS if sp in layout.folders
        ]
        result = _merged(spec, parts)
    else:
        result = loader(str(layout.folder(split, spec)), options)
    result.spec = spec
    result.split_kind = OFFICIAL
    return result


def _merged(spec: str, parts: list[tuple[str, LoadResult]]) -> LoadResult:
    """One LoadResult of several split folders; its content hash covers all of them."""
    h = hashlib.sha1()
    for sp, r in parts:
        h.update(f"{sp}:{r.content_hash};".encode())
    states = {r.cache for _, r in parts}
    return LoadResult(
        spec=spec,
        scenes=concat([r.scenes for _, r in parts]),
        rejected=[e for _, r in parts for e in r.rejected],
        n_files=sum(r.n_files for _, r in parts),
        seconds=sum(r.seconds for _, r in parts),
        cache=states.pop() if len(states) == 1 else "miss",
        content_hash=h.hexdigest(),
    )
