"""What a scene and a set of scenes are, by content: digests no path spelling can change.

A scene's digest (`Scene.digest`, `mpbench.core.scene.scene_digest`) hashes what a model sees and
is scored on, not its id or file: the same recording read from a folder, a symlink, an archive
or an unpacked copy has one digest, and a copy under another id is caught too. Stores keep each
scene's digest as a column (`mpbench.data.store`), so a cached dataset's digests are read, not
recomputed.

A set of scenes is the multiset of its digests (`set_digest`): the run identity of what was
scored and what models were fitted on (`mpbench.run.context`). `overlap` counts the scenes two
sets share, which fitting refuses (`mpbench.run.context.RunContext.fit`, `mpbench train`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import xxhash

from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene

_SEP = b"\x00"


def digests_of(scenes: Sequence[Scene]) -> list[str]:
    """Each scene's digest, in order: a Dataset's read from its stores' digest column, a list's
    computed (and kept on each scene)."""
    from mpbench.data.dataset import Dataset

    if isinstance(scenes, Dataset):
        return scenes.digests()
    return [s.digest for s in scenes]


def set_digest(digests: Iterable[str]) -> str:
    """The digest of a multiset of scene digests: the same for the same scenes in any order."""
    h = xxhash.xxh3_128()
    for d in sorted(digests):
        h.update(d.encode())
        h.update(_SEP)
    return h.hexdigest()


DIGEST_BYTES = 16  #: of a scene digest


def pack(digests: Sequence[str]) -> np.ndarray:
    """Scene digests as an (N, 16) uint8 array: compact, for a checkpoint to keep."""
    raw = b"".join(bytes.fromhex(d) for d in digests)
    return np.frombuffer(raw, np.uint8).reshape(len(digests), DIGEST_BYTES).copy()


def unpack(packed: np.ndarray) -> list[str]:
    """The hex digests of `pack`'s array."""
    return [bytes(row).hex() for row in np.asarray(packed, np.uint8).reshape(-1, DIGEST_BYTES)]


@dataclass(frozen=True)
class Overlap:
    """Scenes two sets share by content: `n` in all, `same_id` of them under the same id."""

    n: int
    same_id: int
    example: str | None = None  #: the id of one shared scene of the first set

    def __bool__(self) -> bool:
        return self.n > 0


def overlap(
    a_ids: Sequence[str], a_digests: Sequence[str], b_ids: Sequence[str], b_digests: Sequence[str]
) -> Overlap:
    """How many scenes of set a have their content in set b (and how many of those under the
    same id there)."""
    b_by_digest: dict[str, set[str]] = {}
    for sid, d in zip(b_ids, b_digests, strict=True):
        b_by_digest.setdefault(d, set()).add(sid)
    n = same = 0
    example = None
    for sid, d in zip(a_ids, a_digests, strict=True):
        ids = b_by_digest.get(d)
        if ids is None:
            continue
        n += 1
        same += sid in ids
        example = example or sid
    return Overlap(n, same, example)


def ids_of(scenes: Sequence[Scene]) -> list[str]:
    """The scenes' ids, in order (a Dataset's read from its stores alone)."""
    from mpbench.data.dataset import Dataset

    if isinstance(scenes, Dataset):
        return scenes.scene_ids()
    return [s.scene_id for s in scenes]


def check_disjoint(fit: Sequence[Scene], fit_name: str, scored: Sequence[Scene], scored_name: str):
    """MpbenchError of one line if scenes fitted on (`fit`, named `fit_name`) are among the
    scenes scored or selected on (`scored`, named `scored_name`), compared by content."""
    shared = overlap(ids_of(fit), digests_of(fit), ids_of(scored), digests_of(scored))
    if not shared:
        return
    ids = (
        "all under the same ids"
        if shared.same_id == shared.n
        else f"{shared.same_id} under the same ids"
    )
    raise MpbenchError(
        f"{fit_name} and {scored_name} share {shared.n:,} of {len(fit):,} scenes by content "
        f"({ids}; e.g. {shared.example}): a model fitted on them would be scored on scenes it "
        "has seen; fit on data that excludes the scored scenes"
    )
