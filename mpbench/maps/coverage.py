"""How well a map source covers a set of scenes: the `--map` part of `mpbench data info`."""

from __future__ import annotations

import re
import time
from collections import Counter
from dataclasses import dataclass, field

from mpbench.core.scene import Scene


@dataclass
class Coverage:
    """Scenes with a map, and focal-agent points (valid ones) inside the drivable area."""

    spec: str
    scenes: int = 0
    with_map: int = 0
    sources: Counter = field(default_factory=Counter)  #: map source -> scenes it served
    no_map: Counter = field(default_factory=Counter)  #: reason -> scenes without a map
    mostly_inside: int = 0  #: scenes with over half their focal points in the drivable area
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
        obs_in, fut_in = int(hit.map.contains(obs).sum()), int(hit.map.contains(fut).sum())
        cov.obs_inside += obs_in
        cov.obs_points += len(obs)
        cov.fut_inside += fut_in
        cov.fut_points += len(fut)
        cov.mostly_inside += 2 * (obs_in + fut_in) > len(obs) + len(fut)
    cov.seconds = time.perf_counter() - start
    return cov


def _short(source: str) -> str:
    """'av2:/long/path/to/log_map_archive_x.json' -> 'av2:log_map_archive_x.json'."""
    return re.sub(r"(\w+:)\S*/([^/\s]+)", r"\1\2", source)


def coverage_rows(cov: Coverage) -> list[tuple[str, str]]:
    rows = [
        ("map", cov.spec),
        ("scenes with a map", cov.share(cov.with_map, cov.scenes)),
        (
            "  of which over half the focal points inside",
            cov.share(cov.mostly_inside, cov.with_map),
        ),
        ("focal points in drivable area, observed", cov.share(cov.obs_inside, cov.obs_points)),
        ("focal points in drivable area, future", cov.share(cov.fut_inside, cov.fut_points)),
    ]
    rows += [
        (f"  served by {_short(src)}", f"{n:,} scenes") for src, n in cov.sources.most_common()
    ]
    rows += [(f"  no map: {why}", f"{n:,} scenes") for why, n in cov.no_map.most_common()]
    rows.append(("map load and lookup time", f"{cov.seconds:.2f} s"))
    return rows
