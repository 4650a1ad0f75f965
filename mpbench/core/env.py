"""The environment a figure was measured in: code version, packages, CPU, threads.

Every result mpbench writes carries this header, so a reviewer can tell what produced a number.
"""

from __future__ import annotations

import os
import platform
import shlex
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from mpbench.core.paths import legend, shown_text

#: Packages whose versions change what mpbench measures.
PACKAGES = (
    "mpbench",
    "numpy",
    "pandas",
    "pyarrow",
    "torch",
    "onnx",
    "onnxscript",
    "onnxruntime",
    "fvcore",
    "thop",
    "scikit-learn",
    "shapely",
)


#: OpenMP settings applied before torch loads, unless set already. PASSIVE: idle pool threads
#: sleep instead of spinning. Measured here (2 cores, one busy neighbour): with torch's default
#: (spinning) pool, set_transformer eager at 2 threads took 270 ms a call at N = 1 and 390 ms at
#: N = 10, against 1.9 and 2.4 ms with PASSIVE (1 thread: 2.7 / 2.4 ms against 1.3 / 1.4 ms).
OPENMP_DEFAULTS = {"OMP_WAIT_POLICY": "PASSIVE"}


def apply_openmp_defaults() -> dict[str, str]:
    """Set OPENMP_DEFAULTS in this process's environment where not set, if torch has not been
    imported yet (its OpenMP runtime reads them once, when it loads); returns those set."""
    if "torch" in sys.modules:
        return {}
    applied = {k: v for k, v in OPENMP_DEFAULTS.items() if k not in os.environ}
    os.environ.update(applied)
    return applied


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parents[1]
    try:
        out = subprocess.run(
            ["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def git_revision() -> dict:
    """mpbench's checkout: `git_sha` (None outside a git checkout) and `git_dirty`, whether the
    code differs from that commit (outputs being written, results/ and runs/, do not count)."""
    status = _git("status", "--porcelain", "--untracked-files=no", "--", ".", ":!results", ":!runs")
    return {
        "git_sha": _git("rev-parse", "HEAD"),
        "git_dirty": bool(status) if status is not None else None,
    }


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask, not the machine's total)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def environment(command: str | None = None) -> dict:
    """A JSON-ready description of this machine and checkout, and of the command that ran
    (default: this process's arguments)."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return {
        **git_revision(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "cores": usable_cores(),
        "packages": versions,
        "command": shown_text(command or shlex.join([*invocation(), *sys.argv[1:]])),
    }


def invocation() -> list[str]:
    """How this process was started, as a user would type it: `python -m mpbench.bench.x` for
    a module run with -m (whose argv[0] is a file path), else the script's name (`mpbench`)."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is not None and spec.name:
        return ["python", "-m", spec.name.removesuffix(".__main__")]
    return [Path(sys.argv[0]).name]


def provenance(env: dict) -> str:
    """The Markdown footer every results/ README carries: the command and the environment."""
    packages = ", ".join(f"{k} {v}" for k, v in env["packages"].items())
    command = shown_text(f"{env['command']}")
    placeholders = "".join(f"{line}\n\n" for line in legend([command]))
    return (
        f"Command: `{command}`\n\n{placeholders}"
        f"Environment: git {env['git_sha']} (dirty: {env['git_dirty']}), Python {env['python']}, "
        f"{env['cpu']}, {env['cores']} cores, {packages}\n"
    )


def thread_settings() -> dict:
    """Thread counts that change timings: torch's (if torch is loaded; never imported here) with
    its parallel backends (`torch.__config__.parallel_info()`, by line), the BLAS pools numpy
    uses (via threadpoolctl, if installed), and the variables (thread counts, OpenMP's wait
    policy, KMP_* and GOMP_*)."""
    out: dict = {}
    env = ("OMP_NUM_THREADS", "OMP_WAIT_POLICY", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
    out["env"] = {
        k: v for k, v in sorted(os.environ.items()) if k in env or k.startswith(("KMP_", "GOMP_"))
    }
    torch = sys.modules.get("torch")
    if torch is not None:
        out["torch"] = torch.get_num_threads()
        out["torch_interop"] = torch.get_num_interop_threads()
        info = torch.__config__.parallel_info().splitlines()
        out["torch_parallel"] = [ln.strip() for ln in info if ln.strip()]
    try:
        from threadpoolctl import threadpool_info

        out["blas"] = [
            {"api": i.get("internal_api"), "threads": i.get("num_threads")}
            for i in threadpool_info()
        ]
    except ImportError:
        pass
    return out
