"""Peak memory and speed of training every shipped model at the AV2 task, per allocator setting.

    python -m mpbench.bench.training_memory --out results/training_memory

trains each model of `--models` (default `MODELS`, every shipped learned model) on the first
`--scenes` synthetic train scenes at the AV2 task (5 s observed, 6 s predicted; a joint model,
vectornet_joint, at its multi-agent task av2-multi, as it is trained: `training_task`),
validating on `--val-scenes`, for `--epochs` epochs (no early stop, 1 thread, the default recipe
otherwise), once per allocator setting of `--allocators` (`mpbench.train.memory.ALLOCATORS`:
`training`, what `mpbench train` sets, against `keep_freed`, the setting before it). Each
training is a process of its own (`--child`), which sets its allocator as `mpbench train` does
(executed again with the tunables, then mallopt) and runs `mpbench train`'s loop; one model's
settings run side by side, so that they share the machine's load, one model after the other.
After setup (data encoded) and after every epoch it records the process's peak RSS (VmHWM), its
RSS, CPU user and system seconds, minor page faults, wall seconds and the heap (glibc's
mallinfo2: its size and what is free in it). `training_memory.json` holds every row with its
command and environment, written after each model, so an interrupted run resumes and skips what
is done; README.md renders the table. A child over `--limit-gb` of heap fails its allocation and
is recorded as such, instead of drawing the machine's OOM killer.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

#: The shipped learned models (`mpbench/models/checkpoints/av2/`).
MODELS = ("vectornet", "set_transformer", "set_transformer_goals", "set_transformer_paper",
          "lstm_mhsa", "lstm_mhsa_goals", "vectornet_joint")  # fmt: skip
ALLOCATORS = ("keep_freed", "training")  #: before, after
SCENES, VAL_SCENES, EPOCHS = 4000, 200, 5
#: A child's data limit (RLIMIT_DATA: the heap cannot grow past it), for a machine of 24 GB that
#: others share; a training over it fails, and its row says so with the epochs it ran.
LIMIT_GB = 8.0
TUNABLES = "GLIBC_TUNABLES"
GB = 1e9
MODULE = "mpbench.bench.training_memory"
#: glibc's struct mallinfo2, its fields in order (malloc.h)
MALLINFO2 = ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
             "fordblks", "keepcost")  # fmt: skip


def training_task(model: str) -> str:
    """The task a model trains at here: AV2's, or its multi-agent form for a joint model."""
    from mpbench.models.registry import model_info

    return "av2-multi" if model_info(model).joint else "av2"


def _status_kb(*fields: str) -> list[int]:
    """The kB values of /proc/self/status `fields`, from one read (the peak VmHWM read apart
    from VmRSS could be below it: the process grows between the reads); 0 where absent."""
    lines = Path("/proc/self/status").read_text().splitlines()
    return [next((int(ln.split()[1]) for ln in lines if ln.startswith(f)), 0) for f in fields]


def _heap() -> dict:
    """glibc's mallinfo2: the main heap's size and its free bytes, in GB ({} elsewhere)."""
    import ctypes

    class Info(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in MALLINFO2]

    try:
        fn = ctypes.CDLL(None).mallinfo2
    except (OSError, AttributeError):
        return {}
    fn.restype = Info
    info = fn()
    return {"heap_gb": info.arena / GB, "heap_free_gb": info.fordblks / GB,
            "mapped_gb": info.hblkhd / GB}  # fmt: skip


def snapshot(t0: float) -> dict:
    """This process now: peak and current RSS, CPU seconds, minor faults, wall, the heap."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    peak_kb, rss_kb = _status_kb("VmHWM:", "VmRSS:")
    return {
        "wall_s": time.perf_counter() - t0,
        "user_s": r.ru_utime,
        "sys_s": r.ru_stime,
        "minor_faults": r.ru_minflt,
        "peak_rss_gb": peak_kb * 1024 / GB,
        "rss_gb": rss_kb * 1024 / GB,
        **_heap(),
    }


def child(args: argparse.Namespace) -> int:
    """One training, measured (see the module docstring); its row to `args.row`."""
    from mpbench.train import memory

    allocator = memory.ALLOCATORS[args.allocator]
    memory.restart_with(allocator)
    memory.set_allocator(allocator)
    t0 = time.perf_counter()
    import mpbench.train.loop as loop
    from mpbench.train import TrainSettings
    from mpbench.train.trainer import Trainer

    marks: list[dict] = []

    def mark() -> None:  # the row so far: what a child stopped by --limit-gb leaves
        marks.append(snapshot(t0))
        row = {"setup": marks[0], "epochs": marks[1:], "tunables": os.environ.get(TUNABLES)}
        Path(args.row).write_text(json.dumps(row))

    class Measured(Trainer):
        """`mpbench train`'s Trainer, with a snapshot after setup and after each epoch."""

        def setup(self) -> None:
            super().setup()
            mark()

        def epoch(self, epoch: int) -> bool:
            stop = super().epoch(epoch)
            mark()
            return stop

    loop.Trainer = Measured  # train() runs this one; this process trains nothing else
    settings = TrainSettings(epochs=args.epochs, patience=None, max_scenes=args.scenes,
                             max_val_scenes=args.val_scenes, num_threads=1)  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        loop.train(args.child, "synthetic", "auto", Path(tmp) / "c.pt", settings,
                   progress=False, task=training_task(args.child))  # fmt: skip
    return 0


def _child_cmd(model: str, allocator: str, args, row: Path) -> list[str]:
    return [sys.executable, "-m", MODULE, "--child", model, "--allocator", allocator,
            "--scenes", str(args.scenes), "--val-scenes", str(args.val_scenes),
            "--epochs", str(args.epochs), "--row", str(row)]  # fmt: skip


def _limit(gb: float):
    def apply() -> None:
        n = int(gb * GB)
        resource.setrlimit(resource.RLIMIT_DATA, (n, n))

    return apply


def measure_model(model: str, args, work: Path) -> list[dict]:
    """`model` trained once per allocator, side by side, each in its own process."""
    from mpbench.train.memory import ALLOCATORS as SETTINGS

    env = {k: v for k, v in os.environ.items() if k != TUNABLES}  # each child sets its own
    procs = {}
    for name in args.allocators:
        row = work / f"{model}-{name}.json"
        cmd = _child_cmd(model, name, args, row)
        log = open(work / f"{model}-{name}.log", "w")  # noqa: SIM115 (closed below)
        procs[name] = (subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                        preexec_fn=_limit(args.limit_gb)), row, log)  # fmt: skip
    rows = []
    for name, (proc, row, log) in procs.items():
        code = proc.wait()
        log.close()
        out = {
            "model": model,
            "task": training_task(model),
            "allocator": name,
            "setting": asdict(SETTINGS[name]),
            "scenes": args.scenes,
            "val_scenes": args.val_scenes,
            "epochs_asked": args.epochs,
            "limit_gb": args.limit_gb,
        }
        if row.exists():
            out.update(json.loads(row.read_text()))
        if code != 0:
            tail = Path(log.name).read_text()[-600:]
            out["failed"] = f"exit {code}: {tail.strip().splitlines()[-1] if tail.strip() else ''}"
        rows.append(out)
    return rows


def main(argv: list[str] | None = None) -> int:
    from mpbench.bench import bench_command

    ap = argparse.ArgumentParser(prog=f"python -m {MODULE}", description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, help="results folder (not with --child)")
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--allocators", default=",".join(ALLOCATORS))
    ap.add_argument("--scenes", type=int, default=SCENES)
    ap.add_argument("--val-scenes", type=int, default=VAL_SCENES)
    ap.add_argument("--epochs", type=int, default=EPOCHS)
    ap.add_argument("--limit-gb", type=float, default=LIMIT_GB)
    ap.add_argument("--child", metavar="MODEL", help=argparse.SUPPRESS)
    ap.add_argument("--allocator", help=argparse.SUPPRESS)
    ap.add_argument("--row", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return child(args)
    if args.out is None:
        ap.error("--out is required")
    from mpbench.train.memory import ALLOCATORS as SETTINGS

    args.models, args.allocators = args.models.split(","), args.allocators.split(",")
    bad = [m for m in args.allocators if m not in SETTINGS]
    if bad:
        ap.error(f"--allocators: unknown {bad}; known: {', '.join(SETTINGS)}")
    return run(args, bench_command(MODULE, argv))


def _key(row: dict) -> tuple:
    """What makes two rows the same measurement."""
    return row["model"], row["allocator"], row["scenes"], row["epochs_asked"]


def run(args, command: str) -> int:
    """Measure every model not recorded yet, then render README.md."""
    from mpbench.core.atomic import atomic_write_json, atomic_write_text
    from mpbench.core.env import environment, provenance
    from mpbench.core.log import say
    from mpbench.core.paths import shown_json, shown_text
    from mpbench.report.training_memory import render

    args.out.mkdir(parents=True, exist_ok=True)
    file = args.out / "training_memory.json"

    def recorded() -> list[dict]:
        return json.loads(file.read_text())["rows"] if file.exists() else []

    def done(model: str, allocator: str) -> bool:
        key = (model, allocator, args.scenes, args.epochs)
        return any(_key(r) == key and "failed" not in r for r in recorded())

    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for model in args.models:
            todo = [a for a in args.allocators if not done(model, a)]
            if not todo:
                continue
            say(f"training_memory: {model} ({', '.join(todo)}), {args.scenes} scenes")
            sub = argparse.Namespace(**{**vars(args), "allocators": todo})
            env = environment(command)
            new = [{**r, "command": command, "env": env} for r in measure_model(model, sub, work)]
            keys = {_key(n) for n in new}
            keep = [r for r in recorded() if _key(r) not in keys]
            atomic_write_json(file, shown_json({"rows": [*keep, *new]}))
    rows = recorded()
    text = render(rows, command) + "\n\n" + provenance(environment(command))
    atomic_write_text(args.out / "README.md", shown_text(text))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
