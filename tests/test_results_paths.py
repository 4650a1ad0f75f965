"""results/ names no builder's folders: every path in it is relative to the repository,
../shared/..., or a placeholder (`mpbench.core.paths`), never an absolute path of this machine."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: An absolute path into a machine's own folders: a '/' that starts a path (not inside one).
ABSOLUTE = re.compile(rb"(?<![\w.$~/-])/(?:work|tmp|root|home|private)/")
NEWLINE = b"\n"


def test_no_file_under_results_holds_an_absolute_path():
    found = []
    for path in sorted((ROOT / "results").rglob("*")):
        if path.is_file():
            data = path.read_bytes()
            found += [
                f"{path.relative_to(ROOT)}:{data.count(NEWLINE, 0, m.start()) + 1}"
                for m in ABSOLUTE.finditer(data)
            ][:3]
    assert not found, f"absolute paths under results/ (show them with mpbench.core.paths): {found}"


def test_the_check_finds_what_it_must():
    """The pattern catches a builder's folders wherever a path starts, not a name inside one."""
    hits = [b"--out /work/x", b'"path": "/tmp/a.onnx"', b"av1:/home/u/d", b"`/root/c`"]
    misses = [b"$TMPDIR/mpbench-onnx/home/home.onnx", b"../shared/data/x", b"results/tmp/x"]
    assert all(ABSOLUTE.search(h) for h in hits)
    assert not any(ABSOLUTE.search(m) for m in misses)
