"""Benchmark: the Argoverse 1 loader against the path the official argoverse-api loader takes.

The reference reads each CSV with `pandas.read_csv` and turns it into arrays with a per-track
`groupby`, as argoverse-api's `ArgoverseForecastingLoader` does. Both run in one process, on the
same files, interleaved chunk by chunk so that machine noise hits both alike. Then mpbench's
loader runs as a user runs it (all cores, cache off), and the cached repeat load is timed.

    python -m mpbench.bench.av1_loader --data ../shared/data/argoverse1/av1-sample.tar.xz \
        --out results/av1_loader
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from tabulate import tabulate

from mpbench.bench import bench_command, publish
from mpbench.core.atomic import umask_mode
from mpbench.core.cache_keys import default_cache_dir
from mpbench.core.env import usable_cores
from mpbench.data.av1 import parse_av1_batch
from mpbench.data.bulk import LoadOptions, parse_items
from mpbench.data.files import digest_file, is_archive, list_files
from mpbench.data.sources import load_source

CHUNK = 250  #: files per interleaved A/B step
REPEATS = 5  #: passes of each timed whole-source load


def reference_load(path: Path) -> dict:
    """The reference path: `pandas.read_csv` (as argoverse-api's loader), then per track, by
    `groupby("TRACK_ID")`, its timestamps and `[["X", "Y"]]` as a (T, 2) array (the idiom of the
    Argoverse baselines' feature code)."""
    df = pd.read_csv(path)
    tracks = {
        track_id: (g["TIMESTAMP"].values, g[["X", "Y"]].values, g["OBJECT_TYPE"].values[0])
        for track_id, g in df.groupby("TRACK_ID")
    }
    return {"city": df["CITY_NAME"].values[0], "timestamps": np.unique(df["TIMESTAMP"]), **tracks}


def unpacked(archive: Path, root: Path) -> Path:
    """Unpack `archive` once under `root` (keyed by its digest); the folder of its CSVs."""
    dest = root / f"unpacked-{digest_file(archive)[:16]}"
    done = dest / ".complete"
    if not done.exists():
        tmp = Path(tempfile.mkdtemp(dir=root, prefix=".unpack-"))
        tmp.chmod(umask_mode(directory=True))
        with tarfile.open(archive) as tar:
            tar.extractall(tmp, filter="data")
        if dest.exists():
            shutil.rmtree(dest)
        tmp.rename(dest)
        done.touch()
    return dest


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _touch(result) -> float:
    """Read every array of every scene once (pages a memory-mapped pack in)."""
    return sum(
        float(np.nansum(s.xy)) + int(s.valid.sum()) + float(s.timestamps.sum()) + len(s.track_ids)
        for s in result.scenes
    )


def measure(data: Path, cache_root: Path) -> dict:
    folder = unpacked(data, cache_root) if is_archive(data) else data
    files = list_files(folder, ".csv")
    serial = LoadOptions(workers=1, cache=False, progress=False)
    t_ref = t_ours = 0.0
    for i in range(0, len(files), CHUNK):
        chunk = files[i : i + CHUNK]
        t_ref += _timed(lambda c=chunk: [reference_load(f) for f in c])
        t_ours += _timed(
            lambda c=chunk: parse_items([(str(f), f) for f in c], parse_av1_batch, serial, len(c))
        )
    n = len(files)
    spec = f"av1:{folder}"
    no_cache = LoadOptions(cache=False, progress=False)
    parallel = [_timed(lambda: load_source(spec, options=no_cache)) for _ in range(REPEATS)]

    with tempfile.TemporaryDirectory(dir=cache_root) as tmp:
        cached = LoadOptions(cache_dir=Path(tmp), progress=False)
        first = load_source(spec, options=cached)
        reload = [load_source(spec, options=cached) for _ in range(REPEATS)]
        # Packs are memory-mapped: time a reload that then reads every array once, too.
        touched = [
            _timed(lambda: _touch(load_source(spec, options=cached))) for _ in range(REPEATS)
        ]
        if first.cache != "miss" or any(r.cache != "hit" for r in reload):
            raise RuntimeError("the cache did not behave: expected one miss, then hits")
        arch = {}
        if is_archive(data):
            aspec = f"av1:{data}"
            arch_cold = load_source(aspec, options=cached)
            arch_reload = [load_source(aspec, options=cached) for _ in range(REPEATS)]
            arch = {
                "archive_stream_load_s": arch_cold.seconds,
                "archive_cached_reload_s": [r.seconds for r in arch_reload],
            }

    ref_ms = 1000 * t_ref / n
    par_ms = 1000 * statistics.median(parallel) / n
    return {
        "files": n,
        "scenes": len(first.scenes),
        "rejected": len(first.rejected),
        "reference_ms_per_file": ref_ms,
        "mpbench_serial_ms_per_file": 1000 * t_ours / n,
        "mpbench_parallel_ms_per_file": par_ms,
        "workers": usable_cores(),
        "speedup_serial": t_ref / t_ours,
        "speedup_parallel": ref_ms / par_ms,
        "parallel_load_s": parallel,
        "cached_reload_s": [r.seconds for r in reload],
        "cached_reload_and_read_s": touched,
        **arch,
    }


def render(r: dict) -> str:
    med = statistics.median
    rows = [
        ("files", f"{r['files']:,}"),
        ("reference (pandas read_csv + groupby), ms / file", f"{r['reference_ms_per_file']:.2f}"),
        ("mpbench, 1 process, ms / file", f"{r['mpbench_serial_ms_per_file']:.3f}"),
        (
            f"mpbench, {r['workers']} processes (cache off), ms / file",
            f"{r['mpbench_parallel_ms_per_file']:.3f}",
        ),
        ("throughput ratio, 1 process", f"{r['speedup_serial']:.1f}x"),
        (f"throughput ratio, {r['workers']} processes", f"{r['speedup_parallel']:.1f}x"),
        (
            f"cached reload of the folder, s (median of {len(r['cached_reload_s'])})",
            f"{med(r['cached_reload_s']):.3f}",
        ),
        (
            "cached reload, then one read of every array, s (median)",
            f"{med(r['cached_reload_and_read_s']):.3f}",
        ),
    ]
    if "archive_stream_load_s" in r:
        rows += [
            ("archive streamed, cache off, s", f"{r['archive_stream_load_s']:.2f}"),
            (
                "cached reload of the archive, s (median)",
                f"{med(r['archive_cached_reload_s']):.3f}",
            ),
        ]
    return "# Argoverse 1 loader against the argoverse-api reference path\n\n" + tabulate(
        rows, headers=["", "value"], tablefmt="github"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, required=True, help="AV1 folder of CSVs or tar archive")
    p.add_argument("--out", type=Path, required=True, help="folder for result.json and README.md")
    p.add_argument("--cache-root", type=Path, default=default_cache_dir() / "bench")
    args = p.parse_args(argv)
    args.cache_root.mkdir(parents=True, exist_ok=True)
    command = bench_command(__spec__.name, argv)
    print(publish(args.out, command, lambda: measure(args.data, args.cache_root), render))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
