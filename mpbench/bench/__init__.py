"""Benchmarks that measure, never gate; each writes its figures and environment under results/."""

from __future__ import annotations

import shlex
import sys
from collections.abc import Callable
from pathlib import Path

from mpbench.core.atomic import atomic_write_json, atomic_write_text
from mpbench.core.env import environment, provenance


def bench_command(module: str, argv: list[str] | None) -> str:
    """The command line that reruns a benchmark module, as recorded with its results."""
    return shlex.join(["python", "-m", module, *(sys.argv[1:] if argv is None else argv)])


def publish(out: Path, command: str, measure: Callable[[], object], render: Callable) -> str:
    """Run `measure()`, then write `out/result.json` (environment + result) and `out/README.md`
    (`render(result)` and the provenance footer) atomically; the README's text."""
    env = environment(command)
    result = measure()
    atomic_write_json(Path(out) / "result.json", {"environment": env, "result": result})
    text = render(result).rstrip() + "\n\n" + provenance(env)
    atomic_write_text(Path(out) / "README.md", text)
    return text
