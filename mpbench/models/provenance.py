"""Where a registered model's code came from, recorded beside its weights' digest in the run.

The code that makes a model's numbers is its factory's module. `code_provenance(module)` names
it: for a built-in model (`registry.BUILTIN_MODULES`), mpbench's version and git revision, as
the run header records them; for a module of an installed distribution (found through
`importlib.metadata.packages_distributions()` from its top-level package), that distribution's
name and version, and for an editable install, whose version does not move when its code does,
a digest of its source too; for a module from no installed distribution (`--import` of a file
in the current folder), a digest of its source: SHA-256 over the top-level package's `.py`
files (their paths relative to it and their bytes), or over the one file of a plain module.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path

#: Distribution of the built-in models (mpbench's own `baselines/` and `mpbench/models/`).
BUILTIN_DISTRIBUTION = "mpbench"
#: The fields that say a plug-in's code changed: a resumed run refuses to mix its records.
CODE_FIELDS = ("distribution", "version", "source_sha256")


@dataclass(frozen=True)
class Provenance:
    """A model's code: its module and whichever of the fields below apply (module docstring)."""

    module: str  #: the factory's module
    distribution: str | None = None  #: the installed distribution that owns it
    version: str | None = None  #: that distribution's version
    editable: bool | None = None  #: installed editable (`pip install -e`): see `source_sha256`
    source_sha256: str | None = None  #: digest of its source (no distribution, or editable)
    source_files: int | None = None  #: files the digest is over
    git_sha: str | None = None  #: mpbench's commit, for a built-in model
    git_dirty: bool | None = None  #: whether mpbench's code differs from that commit

    def to_json(self) -> dict:
        return {k: v for k, v in asdict(self).items() if v is not None}


def _source_files(top: str) -> tuple[Path, list[Path]]:
    """(root, the `.py` files) of top-level module or package `top`; ([] where it has none)."""
    spec = importlib.util.find_spec(top)
    if spec is None:
        return Path(), []
    if spec.submodule_search_locations:
        roots = [Path(p) for p in spec.submodule_search_locations]
        root = roots[0].parent
        return root, sorted(f for r in roots for f in r.rglob("*.py"))
    if spec.origin and spec.origin.endswith(".py"):
        origin = Path(spec.origin)
        return origin.parent, [origin]
    return Path(), []


def source_digest(top: str) -> tuple[str | None, int]:
    """SHA-256 of top-level module `top`'s source files (paths and bytes), and their count;
    (None, 0) where it has no `.py` source (a compiled extension)."""
    root, files = _source_files(top)
    if not files:
        return None, 0
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.hexdigest(), len(files)


def _editable(dist: metadata.Distribution) -> bool:
    """Whether `dist` was installed editable (its `direct_url.json` says so, PEP 610)."""
    text = dist.read_text("direct_url.json")
    if not text:
        return False
    try:
        return bool(json.loads(text).get("dir_info", {}).get("editable", False))
    except (ValueError, AttributeError):
        return False


@functools.cache
def code_provenance(module: str, builtin: bool = False) -> Provenance:
    """Where `module`'s code came from (module docstring); `builtin`: one of mpbench's own."""
    from mpbench import __version__
    from mpbench.core.env import git_revision

    if builtin:
        return Provenance(module, BUILTIN_DISTRIBUTION, __version__, **git_revision())
    top = module.split(".")[0]
    owners = sorted(set(metadata.packages_distributions().get(top, ())))
    if owners:
        dist = metadata.distribution(owners[0])
        if not _editable(dist):
            return Provenance(module, dist.metadata["Name"], dist.version)
        digest, n = source_digest(top)
        return Provenance(module, dist.metadata["Name"], dist.version, True, digest, n)
    digest, n = source_digest(top)
    return Provenance(module, source_sha256=digest, source_files=n)
