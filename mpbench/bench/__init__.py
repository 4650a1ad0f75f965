"""Benchmarks that measure, never gate; each writes its figures and environment under results/."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

from mpbench.core.atomic import atomic_write_json, atomic_write_text
from mpbench.core.env import environment, provenance
from mpbench.core.paths import shown_command, shown_json, shown_text


def bench_command(module: str, argv: list[str] | None) -> str:
    """The command line that reruns a benchmark module, as recorded with its results (its paths
    shown as a reader's, `mpbench.core.paths`)."""
    return shown_command(["python", "-m", module, *(sys.argv[1:] if argv is None else argv)])


def publish(out: Path, command: str, measure: Callable[[], object], render: Callable) -> str:
    """Run `measure()`, then write `out/result.json` (environment + result) and `out/README.md`
    (`render(result)` and the provenance footer) atomically, their paths shown as a reader's;
    the README's text."""
    env = environment(command)
    result = measure()
    atomic_write_json(Path(out) / "result.json", shown_json({"environment": env, "result": result}))
    text = shown_text(render(result).rstrip() + "\n\n" + provenance(env))
    atomic_write_text(Path(out) / "README.md", text)
    return text
