"""The `synthetic` data source: seeded scenes from the synthetic world, with its own splits.

`synthetic` alone is a fixed default set: train / val / test of DEFAULT_SPLITS scenes, seed 0, on
world 0, the agent count varying per scene like the real data's. Options, comma separated:
`agents=N` (1..512, the focal agent included) fixes every scene's agent count; `scenes=M` makes a
set of M scenes (split 80 / 10 / 10 by index); `seed=S` draws other scenes; `world=W` another
road network. Scene i of a split depends only on (seed, split, i, agents, world, length), so a
split can be generated alone, and its ids (`syn0-val-000042`) name their split.

Scenes are as long as the task they are loaded for (`LoadOptions.task`, else the source's own,
av1): task.t_obs observed and task.horizon future steps, up to 11 s in all. Argoverse 1's length
(20 + 30) is the default set above; any other is a set of its own, drawn from other seeds, made
as Argoverse 2 records scenes (`scenes.settings_for`), with ids that name the length
(`syn0-o50f60-val-000042`), so predictions for one length are never scored on another.

Generation runs in batches of BATCH scenes across processes, written as they come into a store
per split (`mpbench.data.store`) keyed by the generator's version, settings and options, so a
repeat load is a cache hit and a large set is never held in memory while it is made.
"""

from __future__ import annotations

import itertools
import time
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import Future
from dataclasses import dataclass

from tqdm import tqdm

from mpbench.core.cache_keys import cache_key, content_key
from mpbench.core.env import usable_cores
from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.core.task import Task, resolve_task
from mpbench.core.workers import process_pool
from mpbench.data.bulk import MAX_IN_FLIGHT_PER_WORKER, LoadOptions, LoadResult
from mpbench.data.cache import SceneCache
from mpbench.data.dataset import concat
from mpbench.data.sources import register_source
from mpbench.data.splits import ALL, SPLITS, check_split
from mpbench.data.synthetic.scenes import DEFAULT_SCENES, SceneSettings, make_scenes, settings_for
from mpbench.data.synthetic.traffic import DEFAULT_DRIVERS
from mpbench.data.synthetic.world import DEFAULT_WORLD, build_world, world_map
from mpbench.maps.provider import register_own_map
from mpbench.maps.raster import DrivableMap

#: Bump when generation changes what a seed turns into (settings changes are keyed already).
GENERATOR_VERSION = 1
USAGE = "synthetic[:agents=N,scenes=M,seed=S,world=W]"
DEFAULT_SPLITS = {"train": 4000, "val": 500, "test": 500}
SPLIT_SHARES = {"val": 0.1, "test": 0.1}  #: of `scenes=M`; train takes the rest
MAX_AGENTS = 512
BATCH = 64  #: scenes simulated together; a scene's batch is fixed by its index
_SPLIT_CODE = {"train": 1, "val": 2, "test": 3}
_KNOWN = ("agents", "scenes", "seed", "world")


@dataclass(frozen=True)
class SyntheticOptions:
    agents: int | None = None  #: None: drawn per scene (5 to 183, median 33)
    scenes: int | None = None  #: None: DEFAULT_SPLITS
    seed: int = 0
    world: int = 0

    def split_sizes(self) -> dict[str, int]:
        if self.scenes is None:
            return dict(DEFAULT_SPLITS)
        val, test = (int(self.scenes * SPLIT_SHARES[k]) for k in ("val", "test"))
        return {"train": self.scenes - val - test, "val": val, "test": test}

    def canonical(self) -> str:
        return f"agents={self.agents},scenes={self.scenes},seed={self.seed},world={self.world}"


def parse_options(arg: str) -> SyntheticOptions:
    """`agents=64,scenes=100` -> SyntheticOptions; MpbenchError (one line) on a bad option."""
    spec = f"synthetic:{arg}"
    values: dict[str, int] = {}
    for item in filter(None, (x.strip() for x in arg.split(","))):
        key, eq, text = (x.strip() for x in item.partition("="))
        if not eq:
            raise MpbenchError(f"{spec}: {item!r} is not KEY=VALUE (options: {', '.join(_KNOWN)})")
        if key not in _KNOWN:
            raise MpbenchError(f"{spec}: unknown option {key!r} (options: {', '.join(_KNOWN)})")
        if key in values:
            raise MpbenchError(f"{spec}: {key} is given twice")
        try:
            values[key] = int(text)
        except ValueError:
            raise MpbenchError(f"{spec}: {key} must be an integer, got {text!r}") from None
    if "agents" in values and not 1 <= values["agents"] <= MAX_AGENTS:
        raise MpbenchError(f"{spec}: agents must be 1 to {MAX_AGENTS}")
    if "scenes" in values and values["scenes"] < 1:
        raise MpbenchError(f"{spec}: scenes must be 1 or more")
    for key in ("seed", "world"):
        if values.get(key, 0) < 0:
            raise MpbenchError(f"{spec}: {key} must be 0 or more")
    return SyntheticOptions(**values)


def _is_default_length(st: SceneSettings) -> bool:
    return (st.t_obs, st.t_fut) == (DEFAULT_SCENES.t_obs, DEFAULT_SCENES.t_fut)


def scene_id(opts: SyntheticOptions, split: str, index: int, st: SceneSettings = DEFAULT_SCENES):
    agents = f"-a{opts.agents}" if opts.agents is not None else ""
    world = f"-w{opts.world}" if opts.world else ""
    length = "" if _is_default_length(st) else f"-o{st.t_obs}f{st.t_fut}"
    return f"syn{opts.seed}{world}{agents}{length}-{split}-{index:06d}"


def requests(
    opts: SyntheticOptions, split: str, st: SceneSettings = DEFAULT_SCENES
) -> list[tuple[str, tuple[int, ...], int | None]]:
    """(scene_id, seed, agents) of every scene of a split of scenes made by `st`, in order."""
    code = _SPLIT_CODE[split]
    length = () if _is_default_length(st) else (st.t_obs, st.t_fut)
    seed = (GENERATOR_VERSION, opts.seed, code)
    return [
        (scene_id(opts, split, i, st), (*seed, i, *length), opts.agents)
        for i in range(opts.split_sizes()[split])
    ]


def scene_settings(task: Task | None) -> SceneSettings:
    """How the scenes of `task` (None: the source's own, av1) are made."""
    task = resolve_task(task, "synthetic")
    return settings_for(task.t_obs, task.horizon)


def _batch(world_seed: int, reqs: list, st: SceneSettings) -> list[Scene]:
    return make_scenes(build_world(world_seed), reqs, st)


def iter_generated(
    opts: SyntheticOptions,
    split: str,
    workers: int | None = None,
    progress: bool = False,
    st: SceneSettings = DEFAULT_SCENES,
) -> Iterator[Scene]:
    """Every scene of one split in order, generated across `workers` processes (None: every
    core), at most MAX_IN_FLIGHT_PER_WORKER batches per worker ahead of the consumer."""
    reqs = requests(opts, split, st)
    build_world(opts.world)  # before forking, so that workers inherit it
    batches = [reqs[i : i + BATCH] for i in range(0, len(reqs), BATCH)]
    workers = min(workers or usable_cores(), len(batches))
    bar = tqdm(total=len(reqs), unit="scene", disable=None if progress else True, leave=False)
    try:
        if workers <= 1:
            for b in batches:
                yield from _batch(opts.world, b, st)
                bar.update(len(b))
            return
        with process_pool(workers) as pool:
            queue: deque[Future] = deque()
            todo = iter(batches)
            for b in itertools.islice(todo, workers * MAX_IN_FLIGHT_PER_WORKER):
                queue.append(pool.submit(_batch, opts.world, b, st))
            while queue:
                scenes = queue.popleft().result()
                b = next(todo, None)
                if b is not None:
                    queue.append(pool.submit(_batch, opts.world, b, st))
                yield from scenes
                bar.update(len(scenes))
    finally:
        bar.close()


def _parts(opts: SyntheticOptions, split: str, st: SceneSettings = DEFAULT_SCENES) -> list[str]:
    """What the scenes of a split are made from: the generator's version and settings."""
    settings = f"{DEFAULT_WORLD!r} {st!r} {DEFAULT_DRIVERS!r}"
    return ["synthetic", f"generator {GENERATOR_VERSION}", settings, opts.canonical(), split]


@register_source("synthetic", USAGE, own_splits=True)
def load_synthetic(arg: str, options: LoadOptions, split: str = ALL) -> LoadResult:
    """`synthetic[:OPTIONS]`: the scenes of `split` (all three splits for "all"), chosen by the
    generator itself, not by `splits.split_of` (registered with `own_splits`), as long as
    `options.task` asks (None: av1)."""
    start = time.perf_counter()
    check_split(split)
    opts = parse_options(arg)
    st = scene_settings(options.task)
    cache = SceneCache(options.cache_dir) if options.cache else None
    spec = f"synthetic:{arg}" if arg else "synthetic"
    parts: list[Sequence[Scene]] = []
    states = []
    for sp in SPLITS if split == ALL else (split,):
        made = iter_generated(opts, sp, options.workers, options.progress, st)
        if cache is None:
            parts.append(list(made))
            states.append("off")
            continue
        key = cache_key(*_parts(opts, sp, st))
        cached = cache.load(key)
        states.append("hit")
        if cached is None:
            cache.save(key, f"{spec} --split {sp}", made)
            cached = cache.load(key)
            states[-1] = "miss"
        if cached is None:
            raise MpbenchError(f"cache store {cache.path(key)}: cannot be opened after writing it")
        parts.append(cached[0])
    state = "off" if not cache else ("hit" if set(states) == {"hit"} else "miss")
    scenes = concat(parts)
    return LoadResult(
        spec=spec,
        scenes=scenes,
        n_files=len(scenes),
        seconds=time.perf_counter() - start,
        cache=state,
        content_hash=content_key(*_parts(opts, split, st)),
    )


@register_own_map("synthetic:")
def own_map(map_ref: str) -> DrivableMap:
    """The world map a synthetic scene's `map_ref` (`synthetic:seed=N`) names: `--map auto`."""
    return world_map(int(map_ref.split("seed=", 1)[1]))
