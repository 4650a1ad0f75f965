"""pytest-benchmark: the Argoverse 1 loader and the argoverse-api reference path, on one set of
real files. Every test run measures it briefly (pyproject's pytest options); with
`--benchmark-disable` each body runs once, unmeasured. The full side-by-side comparison is
`python -m mpbench.bench.av1_loader`."""

from __future__ import annotations

from pathlib import Path

import pytest

from mpbench.bench.av1_loader import reference_load
from mpbench.data.av1 import parse_av1_batch
from mpbench.data.bulk import LoadOptions, parse_items

SAMPLE = Path(__file__).resolve().parents[2].parent / "shared/data/argoverse1/forecasting_sample"
FILES = sorted((SAMPLE / "data").glob("*.csv"))

pytestmark = pytest.mark.skipif(not FILES, reason=f"no Argoverse 1 CSVs under {SAMPLE}")


def test_mpbench_loader(benchmark):
    opts = LoadOptions(workers=1, cache=False, progress=False)
    scenes, rejected = benchmark(
        parse_items, [(str(f), f) for f in FILES], parse_av1_batch, opts, len(FILES)
    )
    assert len(scenes) == len(FILES) and not rejected


def test_reference_loader(benchmark):
    out = benchmark(lambda: [reference_load(f) for f in FILES])
    assert len(out) == len(FILES)
