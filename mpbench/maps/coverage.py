"""How well a map source covers a set of scenes: the `--map` part of `mpbench data info`."""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

from mpbench.scene import Scene


@dataclass
class Coverage:
    """Scenes with a map, and focal-agent points (valid ones) inside the drivable area."""

    spec: str
    scenes: int = 0
    with_map: int = 0
    sources: Counter = field(default_factory=Counter)  #: map source -> scenes it served
    no_map: Counter = field(default_factory=Counter)  #: reason -> scenes without a map
    obs_inside: int = 0
    obs_points: int = 0
    fut_inside: int = 0
    fut_points: int = 0
    seconds: float = 0.0

    def share(self, num: int, den: int) -> str:
        return f"{num / den:.1%} ({num:,} of {den:,})" if den else "-"


def measure_coverage(scenes: list[Scene], provider) -> Coverage:
    start = time.perf_counter()
    cov = Coverage(spec=provider.spec, scenes=len(scenes))
    for s in scenes:
        hit = provider.lookup(s)
        if hit.map is None:
            cov.no_map[hit.reason] += 1
            continue
        cov.with_map += 1
        cov.sources[hit.reason] += 1
        f = s.focal
        obs = s.xy_obs[f][s.valid_obs[f]]
        fut = s.xy_fut[f][s.valid_fut[f]]
        cov.obs_inside += int(hit.map.contains(obs).sum())
        cov.obs_points += len(obs)
        cov.fut_inside += int(hit.map.contains(fut).sum())
        cov.fut_points += len(fut)
    cov.seconds = time.perf_counter() - start
    return cov


def coverage_rows(cov: Coverage) -> list[tuple[str, str]]:
    rows = [
        ("map", cov.spec),
        ("scenes with a map", cov.share(cov.with_map, cov.scenes)),
        ("focal points in drivable area, observed", cov.share(cov.obs_inside, cov.obs_points)),
        ("focal points in drivable area, future", cov.share(cov.fut_inside, cov.fut_points)),
    ]
    rows += [(f"  served by {src}", f"{n:,} scenes") for src, n in cov.sources.most_common()]
    rows += [(f"  no map: {why}", f"{n:,} scenes") for why, n in cov.no_map.most_common()]
    rows.append(("map load and lookup time", f"{cov.seconds:.2f} s"))
    return rows
