"""Benchmark: generating synthetic scenes (cache off) and writing them as Argoverse 1 CSVs.

Times the `synthetic` source on every core, as a user runs it: SCENES scenes at the default agent
counts (5 to 183 per scene, median 33), then scenes of 512 agents each; then writes the first set
as Argoverse 1 CSVs (one file per scene) and the world's map as Argoverse 1 map files, and, if
the Argoverse 1 parser accepts the synthetic city, reads the CSVs back.

    python -m mpbench.bench.synthetic_gen --out results/synthetic_gen
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from tabulate import tabulate

from mpbench.bench import bench_command, publish
from mpbench.core.env import usable_cores
from mpbench.data.bulk import LoadOptions
from mpbench.data.synthetic import export
from mpbench.data.synthetic.world import build_world

SCENES = 10_000
SCENES_512 = 500  #: scenes of 512 agents


def _load(spec: str) -> tuple[list, float]:
    from mpbench.data.sources import load_source

    t = time.perf_counter()
    r = load_source(spec, options=LoadOptions(cache=False, progress=False))
    return r.scenes, time.perf_counter() - t


def _du(folder: Path) -> int:
    return sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())


def measure(scenes: int, scenes_512: int, tmp: Path) -> dict:
    import mpbench.data.synthetic.source  # noqa: F401  (registers the source)

    t = time.perf_counter()
    build_world(0)
    world_s = time.perf_counter() - t
    default, gen_s = _load(f"synthetic:scenes={scenes}")
    big, gen512_s = _load(f"synthetic:agents=512,scenes={scenes_512}")
    agents = sum(s.n_agents for s in default)
    del big
    csv_dir = tmp / "csv"
    t = time.perf_counter()
    export.write_av1_csvs(default, csv_dir)
    write_s = time.perf_counter() - t
    t = time.perf_counter()
    export.write_av1_map(tmp / "map")
    map_s = time.perf_counter() - t
    out = {
        "workers": usable_cores(),
        "world_build_s": world_s,
        "scenes": len(default),
        "agents": agents,
        "generate_s": gen_s,
        "scenes_per_s": len(default) / gen_s,
        "scenes_512": scenes_512,
        "generate_512_s": gen512_s,
        "scenes_512_per_s": scenes_512 / gen512_s,
        "csv_write_s": write_s,
        "csv_files_per_s": len(default) / write_s,
        "csv_mb": _du(csv_dir) / 1e6,
        "map_write_s": map_s,
        "map_mb": _du(tmp / "map") / 1e6,
    }
    import mpbench.data.av1 as av1

    if "SYN" in av1.CITIES:  # the parser knows the synthetic city: read the files back
        back, read_s = _load(f"av1:{csv_dir}")
        out.update(csv_read_s=read_s, csv_read_scenes=len(back))
    return out


def render(r: dict) -> str:
    rows = [
        ("world build (once per seed), s", f"{r['world_build_s']:.2f}"),
        (f"scenes, default agent counts ({r['agents']:,} agents)", f"{r['scenes']:,}"),
        (f"generation, {r['workers']} processes, cache off, s", f"{r['generate_s']:.1f}"),
        ("scenes / s", f"{r['scenes_per_s']:.0f}"),
        (f"scenes of 512 agents, s ({r['scenes_512']:,} scenes)", f"{r['generate_512_s']:.1f}"),
        ("scenes of 512 agents / s", f"{r['scenes_512_per_s']:.1f}"),
        (f"write as Argoverse 1 CSVs, s ({r['csv_mb']:.0f} MB)", f"{r['csv_write_s']:.1f}"),
        ("CSV files / s", f"{r['csv_files_per_s']:.0f}"),
        (
            f"write the map as Argoverse 1 files, s ({r['map_mb']:.1f} MB)",
            f"{r['map_write_s']:.2f}",
        ),
    ]
    if "csv_read_s" in r:
        rows.append(("read the CSVs back (av1 loader, cache off), s", f"{r['csv_read_s']:.1f}"))
    return "# Synthetic scene generation\n\n" + tabulate(
        rows, headers=["", "value"], tablefmt="github", disable_numparse=True
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True, help="folder for result.json and README.md")
    p.add_argument("--scenes", type=int, default=SCENES)
    p.add_argument("--scenes-512", type=int, default=SCENES_512)
    p.add_argument("--tmp", type=Path, default=None, help="where the CSVs go (then deleted)")
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(dir=args.tmp, prefix="synthetic-gen-"))
    try:
        run = lambda: measure(args.scenes, args.scenes_512, tmp)  # noqa: E731
        print(publish(args.out, bench_command(__spec__.name, argv), run, render))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
