"""Argoverse 1 CSV files built in code, for tests: valid by default, easy to break."""

from __future__ import annotations

import io
import tarfile
from pathlib import Path

import numpy as np

from mpbench.data.av1 import DT

HEADER = "TIMESTAMP,TRACK_ID,OBJECT_TYPE,X,Y,CITY_NAME"
AGENT_ID = "00000000-0000-0000-0000-000000000042"
AV_ID = "00000000-0000-0000-0000-000000000000"
#: OTHERS tracks and the steps at which they have a row: gaps, late starts, early ends.
OTHERS = {
    "00000000-0000-0000-0000-000000001001": [*range(0, 12), *range(15, 50)],  # a hole
    "00000000-0000-0000-0000-000000001002": list(range(0, 30)),  # vanishes
    "00000000-0000-0000-0000-000000001003": list(range(25, 50)),  # future only
    "00000000-0000-0000-0000-000000001004": [3, 4, 9],  # a few scattered rows
}

Row = list[str]  # TIMESTAMP, TRACK_ID, OBJECT_TYPE, X, Y, CITY_NAME, as written


def av1_rows(
    n_steps: int = 50,
    *,
    city: str = "PIT",
    seed: int = 0,
    gap_after: int | None = None,
    gap: float = 0.3,
) -> list[Row]:
    """Rows of a valid Argoverse 1 sequence, sorted by timestamp as the real files are.

    One AGENT and one AV with a row at every step, the OTHERS with gaps; ~0.1 s steps with a
    little jitter (a `gap` seconds step after step `gap_after` if given); coordinates
    ~2,000-4,000 m written with full float64 precision.
    """
    rng = np.random.default_rng(seed)
    steps = DT + rng.uniform(-0.01, 0.01, n_steps)
    steps[0] = 0.0
    if gap_after is not None:
        steps[gap_after + 1] = gap
    ts = 315_969_629.0195 + np.cumsum(steps)
    tracks = [(AV_ID, "AV", range(n_steps)), (AGENT_ID, "AGENT", range(n_steps))]
    tracks += [(tid, "OTHERS", [s for s in st if s < n_steps]) for tid, st in OTHERS.items()]
    start = {tid: rng.uniform(2000, 4000, 2) for tid, _, _ in tracks}
    vel = {tid: rng.uniform(-12, 12, 2) for tid, _, _ in tracks}
    rows = []
    for s in range(n_steps):
        for tid, otype, st in tracks:
            if s in st:
                x, y = start[tid] + vel[tid] * (s * DT) + rng.normal(0, 1e-3, 2)
                rows.append([repr(float(ts[s])), tid, otype, repr(float(x)), repr(float(y)), city])
    return rows


def render(rows: list[Row], header: str = HEADER, *, newline: str = "\n") -> bytes:
    return (newline.join([header, *(",".join(r) for r in rows)]) + newline).encode()


def av1_csv(**kw) -> bytes:
    return render(av1_rows(**kw))


# ---------------------------------------------------------------- files on disk


def write_files(folder: Path, files: dict[str, bytes]) -> list[Path]:
    """Write `files` (relative name -> bytes) below `folder`; their paths, sorted."""
    paths = []
    for name, data in files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        paths.append(path)
    return sorted(paths)


def write_tar(path: Path, members: list[tuple[str, bytes | None]]) -> Path:
    """A tar archive of `members` (name, bytes; None for a folder) in that order, compressed as
    its suffix says: `.tar`, `.tar.gz` or `.tar.xz`."""
    mode = {".gz": "w:gz", ".xz": "w:xz"}.get(path.suffix, "w")
    with tarfile.open(path, mode) as tar:
        for name, data in members:
            info = tarfile.TarInfo(name)
            info.mtime = 1_577_836_800
            if data is None:
                info.type = tarfile.DIRTYPE
                tar.addfile(info)
            else:
                info.size = len(data)
                tar.addfile(info, io.BytesIO(data))
    return path
