"""Datasets of the field's size: parse, store, reopen and score them, timed and measured.

    python -m mpbench.bench.scale --out results/scale [--sizes av1:10000,av2:50000] [--work DIR]

For each dataset (default `SIZES`: 10,000, 40,000 and 205,942 synthetic scenes exported as
Argoverse 1 CSVs, the size of AV1's train split, and 50,000 as Argoverse 2 scenarios with their
parquet files and map archives) it exports the scenes (`mpbench data export`), then runs, each
as a command of its own, measured from outside (`mpbench.bench.measure`: wall time, the peak of
the largest process and of the whole process tree):

- `parse`: `mpbench data info` on a cold cache: the files parsed into the store;
- `reopen`: the source opened again inside a process (`load_source`, after the imports) and
  `info`: the whole `mpbench data info` command, on the warm cache (the median of REPEATS);
- `baselines` / `baselines-2w`: `mpbench run` of constant velocity and nearest neighbour (fitted
  on the train split), in one and in 2 worker processes; `torch` / `torch-2w`: the same for
  `TORCH_MODEL`;
- the store's size on disk.

Argoverse 1 exports are split by scene-id hash and scored on test; Argoverse 2 exports have
the official folders and are scored on val (their test has no future). `--reference TREE`
also times `mpbench run` of the baselines with the code of another checkout (the same commands,
its own cache) on the datasets of at most `--reference-max` scenes: throughput then and now.
Results go to `--out` as `scale.json` (every measurement, its command and the environment),
`scale.md` and `scale.png` (time and memory against dataset size), written after each step, so
a killed run resumes. The exported files and stores are deleted unless `--keep`.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

#: (format, scenes) measured by default: AV1's val-sized and train-sized splits, and AV2's.
SIZES = (("av1", 10_000), ("av1", 40_000), ("av1", 205_942), ("av2", 50_000))
TORCH_MODEL = "lstm_mhsa"
BASELINES = ("constant_velocity", "nearest_neighbour")
REPEATS = 3  #: runs of each warm-cache measurement (the median is reported)
SEED = 11  #: of the exported synthetic scenes
PY = [sys.executable, "-m", "mpbench"]


def _label(fmt: str, n: int) -> str:
    return f"{fmt}:{n}"


def _parse_sizes(text: str) -> list[tuple[str, int]]:
    from mpbench.core.errors import MpbenchError

    out = []
    for item in filter(None, text.split(",")):
        fmt, _, n = item.partition(":")
        if fmt not in ("av1", "av2") or not n.isdigit() or int(n) < 10:
            raise MpbenchError(f"--sizes {item!r}: give FORMAT:SCENES, av1 or av2, 10 or more")
        out.append((fmt, int(n)))
    return out


class Bench:
    """One bench run: its work folder, results file and what it has measured so far."""

    def __init__(self, out: Path, work: Path, reference: Path | None, reference_max: int):
        from mpbench.core.env import environment

        self.out, self.work = out, work
        self.reference, self.reference_max = reference, reference_max
        self.file = out / "scale.json"
        old = json.loads(self.file.read_text()) if self.file.exists() else {}
        self.rows: dict = old.get("rows", {})
        self.env = environment()

    def save(self) -> None:
        from mpbench.core.atomic import atomic_write_json, atomic_write_text
        from mpbench.core.paths import shown_json, shown_text
        from mpbench.report.scale import render, scale_plot

        self.out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(self.file, shown_json({"env": self.env, "rows": self.rows}))
        atomic_write_text(self.out / "scale.md", shown_text(render(self.rows, self.env)))
        scale_plot(self.rows, self.out / "scale.png")

    def step(self, label: str, name: str, cmd: list[str], env: dict | None = None, **extra):
        """Measure `cmd` as step `name` of dataset `label` unless it is recorded already."""
        from mpbench.bench.measure import measure
        from mpbench.core.errors import MpbenchError
        from mpbench.core.log import say

        row = self.rows.setdefault(label, {})
        if name in row:
            return row[name]
        say(f"scale {label}: {name}: {' '.join(cmd)}")
        m = measure(cmd, env)
        if m.returncode != 0:
            raise MpbenchError(f"scale {label}: {name} failed ({m.returncode}): {m.output[-800:]}")
        row[name] = {**m.to_json(), "command": " ".join(cmd), **extra}
        self.save()
        return row[name]


def _reopen_cmd(spec: str, cache: Path) -> list[str]:
    code = (
        "import json, time\n"
        "from mpbench.data.bulk import LoadOptions\n"
        "from mpbench.data.sources import load_source\n"
        "t = time.perf_counter()\n"
        f"r = load_source({spec!r}, 'all', LoadOptions(cache_dir={str(cache)!r}))\n"
        "n = len(r.scenes)\n"
        "print(json.dumps({'seconds': time.perf_counter() - t, 'cache': r.cache, 'scenes': n}))\n"
    )
    return [sys.executable, "-c", code]


def _run_cmd(models, spec, split, cache: Path, out: Path, workers: int | None) -> list[str]:
    """`mpbench run` of the accuracy suite (no int8 rows); `workers` None: the option left out
    (code that predates scoring workers)."""
    cmd = [*PY, "run", *(a for m in models for a in ("--model", m)), "--suite", "accuracy"]
    cmd += ["--data", spec, "--split", split, "--cache-dir", str(cache), "--out", str(out)]
    cmd += ["--runtime", "torch-eager"]
    return cmd if workers is None else [*cmd, "--workers", str(workers)]


def _scored(out: Path) -> int:
    return json.loads((out / "run.json").read_text())["header"]["n_scenes"]


#: The runs of every dataset: (step, models, worker processes).
RUN_STEPS = (
    ("baselines", BASELINES, 1),
    ("baselines-2w", BASELINES, 2),
    ("torch", (TORCH_MODEL,), 1),
    ("torch-2w", (TORCH_MODEL,), 2),
)


class Dataset:
    """Where one dataset of the bench lives, and how it is read."""

    def __init__(self, work: Path, fmt: str, n: int):
        self.fmt, self.n, self.label = fmt, n, _label(fmt, n)
        self.root = work / f"{fmt}-{n}"
        self.data, self.cache = self.root / "data", self.root / "cache"
        self.spec = f"av1:{self.data / 'data'}" if fmt == "av1" else f"av2:{self.data}"
        self.split = "test" if fmt == "av1" else "val"  #: AV2's exported test has no future

    def export_cmd(self) -> list[str]:
        fmt = ["--format", "av2"] if self.fmt == "av2" else []
        source = f"synthetic:scenes={self.n},seed={SEED}"
        return [*PY, "data", "export", source, "--out", str(self.data), *fmt,
                "--cache-dir", str(self.root / "gen-cache")]  # fmt: skip

    def info_cmd(self, cache: Path | None = None) -> list[str]:
        return [*PY, "data", "info", self.spec, "--cache-dir", str(cache or self.cache)]

    def store_gb(self) -> float:
        files = (f for f in self.cache.glob("store-*/**/*") if f.is_file())
        return sum(f.stat().st_size for f in files) / 1e9


def measure_dataset(bench: Bench, fmt: str, n: int, keep: bool) -> None:
    """Every step of one dataset (see the module docstring)."""
    ds = Dataset(bench.work, fmt, n)
    if not bench.rows.get(ds.label, {}).get("done"):
        bench.step(ds.label, "export", ds.export_cmd())
        shutil.rmtree(ds.root / "gen-cache", ignore_errors=True)
        bench.step(ds.label, "parse", ds.info_cmd())
        bench.rows[ds.label].update(scenes=n, store_gb=ds.store_gb())
        for i in range(REPEATS):
            step = bench.step(ds.label, f"reopen#{i}", _reopen_cmd(ds.spec, ds.cache))
            step["inner"] = json.loads(step["output"].strip().splitlines()[-1])
            bench.step(ds.label, f"info#{i}", ds.info_cmd())
        for name, models, workers in RUN_STEPS:
            _run(
                bench,
                ds,
                name,
                _run_cmd(models, ds.spec, ds.split, ds.cache, ds.root / name, workers),
            )
        if bench.reference is not None and n <= bench.reference_max:
            _reference(bench, ds)
        bench.rows[ds.label]["done"] = True
        bench.save()
    if not keep:
        shutil.rmtree(ds.root, ignore_errors=True)


def _run(bench: Bench, ds: Dataset, name: str, cmd: list[str], env=None, **extra) -> None:
    """A run step, into a fresh folder (the cmd's --out), with the scenes it scored."""
    if name in bench.rows.get(ds.label, {}):
        return
    out = Path(cmd[cmd.index("--out") + 1])
    shutil.rmtree(out, ignore_errors=True)
    bench.step(ds.label, name, cmd, env, **extra)
    bench.rows[ds.label][name]["scored"] = _scored(out)


def _reference(bench: Bench, ds: Dataset) -> None:
    """The baselines' run with the code of `bench.reference` (its own cache, parsed first)."""
    import os

    env = {**os.environ, "PYTHONPATH": str(bench.reference)}
    cache = ds.root / "ref-cache"
    bench.step(ds.label, "reference-parse", ds.info_cmd(cache), env)
    cmd = _run_cmd(BASELINES, ds.spec, ds.split, cache, ds.root / "reference", None)
    _run(bench, ds, "reference", cmd, env, tree=str(bench.reference))


def main(argv: list[str] | None = None) -> int:
    from mpbench.core.errors import MpbenchError

    ap = argparse.ArgumentParser(prog="python -m mpbench.bench.scale")
    ap.add_argument("--out", type=Path, required=True, help="where scale.json/.md/.png go")
    ap.add_argument("--sizes", help="FORMAT:SCENES,... (default: " + ",".join(
        _label(*s) for s in SIZES) + ")")  # fmt: skip
    ap.add_argument("--work", type=Path, help="where datasets are exported (default: a temp dir)")
    ap.add_argument("--keep", action="store_true", help="keep the exported files and stores")
    ap.add_argument("--reference", type=Path, metavar="TREE", help="another checkout to compare")
    ap.add_argument("--reference-max", type=int, default=40_000, metavar="N")
    args = ap.parse_args(argv)
    try:
        sizes = _parse_sizes(args.sizes) if args.sizes else list(SIZES)
        work = args.work or Path(tempfile.mkdtemp(prefix="mpbench-scale-"))
        bench = Bench(args.out, work, args.reference, args.reference_max)
        for fmt, n in sizes:
            measure_dataset(bench, fmt, n, args.keep)
        bench.save()
    except MpbenchError as e:
        print(f"mpbench: {e}", file=sys.stderr)
        return 2
    print((args.out / "scale.md").read_text(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
