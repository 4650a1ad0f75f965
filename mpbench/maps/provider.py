"""Which map serves which scene: `--map auto | none | SPEC[+SPEC...]`.

SPEC is `osm:DIR` (optionally `osm:DIR,half_width=M`), `av1:DIR` or `av2:PATH`. With several
joined by `+`, a scene takes the first that covers it. `auto` is the scene's own map: the
synthetic world's, or an Argoverse 2 scenario's `log_map_archive_*.json`; Argoverse 1 scenes carry
none. A map serves a scene when it is of the scene's city and its raster covers the focal agent's
last observed position; otherwise the scene has no map, and the lookup says why.

A source whose scenes carry a map of their own names it in `Scene.map_ref` and registers, for
the prefix of its refs, how to get that map (`register_own_map`): the synthetic world does for
`synthetic:seed=N`; an Argoverse 2 scenario's ref is its map archive's path.

Memory stays bounded on datasets where every scene has a map of its own (Argoverse 2): their
map archives load when a chunk of scenes is scored, behind an LRU of `AV2_MAP_CACHE` maps.
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from mpbench.core.atomic import atomic_write
from mpbench.core.cache_keys import cache_key, default_cache_dir
from mpbench.core.errors import MpbenchError
from mpbench.core.scene import Scene
from mpbench.maps.cities import city_code
from mpbench.maps.raster import DrivableMap

SCHEMES = ("osm", "av1", "av2")
UNKNOWN_CITY = city_code("unknown")
#: Argoverse 2 map archives kept parsed at once (a scenario's is 0.1-0.5 MB parsed: raster, lines).
AV2_MAP_CACHE = 64

#: How a scene's own map is found, by the prefix of its `map_ref`: `fn(map_ref) -> DrivableMap`.
_OWN_MAPS: dict[str, Callable[[str], DrivableMap]] = {}
#: The built-in sources' own maps, registered by these modules when first needed.
_BUILTIN_OWN_MAPS = {"synthetic:": "mpbench.data.synthetic.source"}


def register_own_map(prefix: str) -> Callable:
    """Register `fn(map_ref) -> DrivableMap` for the scenes whose `map_ref` starts with
    `prefix`: `--map auto` then serves them their own map."""

    def add(fn: Callable[[str], DrivableMap]) -> Callable[[str], DrivableMap]:
        _OWN_MAPS[prefix] = fn
        return fn

    return add


def _own_map(ref: str) -> DrivableMap | None:
    """The map a registered source gives for `ref`, or None if no source claims its prefix."""
    for prefix, module in _BUILTIN_OWN_MAPS.items():
        if ref.startswith(prefix) and prefix not in _OWN_MAPS:
            importlib.import_module(module)
    for prefix, fn in _OWN_MAPS.items():
        if ref.startswith(prefix):
            return fn(ref)
    return None


@dataclass(frozen=True)
class MapLookup:
    """A scene's map, or None and the reason it has none."""

    map: DrivableMap | None
    reason: str  #: the map's source, or why there is no map


class MapSet:
    """Maps of one backend, by city code; each lookup picks the one covering the scene."""

    def __init__(self, spec: str, maps: list[DrivableMap]):
        self.spec = spec
        self.maps = maps

    def lookup(self, scene: Scene) -> MapLookup:
        city = city_code(scene.city)
        # A map file that does not name its city (an AV2 scenario's own) serves by coverage alone.
        same_city = [m for m in self.maps if m.city in (city, UNKNOWN_CITY)]
        if not same_city:
            cities = ", ".join(sorted({m.city for m in self.maps})) or "none"
            return MapLookup(None, f"no {self.spec} map of city {city} (has: {cities})")
        anchor = scene.frame().origin
        for m in same_city:
            if m.covers(anchor):
                return MapLookup(m, m.source)
        return MapLookup(None, f"outside the {self.spec} maps of {city}")


class AutoMaps:
    """Each scene's own map: the synthetic world's, or its Argoverse 2 map archive."""

    spec = "auto"

    def lookup(self, scene: Scene) -> MapLookup:
        ref = scene.map_ref
        own = _own_map(ref) if ref else None
        if own is not None:
            return MapLookup(own, own.source or ref.split(":", 1)[0])
        if ref and scene.source == "av2":
            m = _av2_map(ref, city_code(scene.city))
            return MapLookup(m, m.source)
        return MapLookup(None, f"{scene.source} scenes carry no map of their own: pass --map SPEC")


class NoMaps:
    spec = "none"

    def lookup(self, scene: Scene) -> MapLookup:
        return MapLookup(None, "--map none")


class FirstOf:
    """Several backends: a scene takes the first map that serves it."""

    def __init__(self, spec: str, parts: list):
        self.spec, self.parts = spec, parts

    def lookup(self, scene: Scene) -> MapLookup:
        reasons = []
        for p in self.parts:
            hit = p.lookup(scene)
            if hit.map is not None:
                return hit
            reasons.append(hit.reason)
        return MapLookup(None, "; ".join(reasons))


@lru_cache(maxsize=AV2_MAP_CACHE)
def _av2_map(path: str, city: str) -> DrivableMap:
    from mpbench.maps.av2 import load_av2_map

    return load_av2_map(Path(path), city=city)


def _options(spec: str, text: str) -> dict[str, float]:
    out = {}
    for item in filter(None, text.split(",")):
        key, sep, value = item.partition("=")
        if key != "half_width" or not sep:
            raise MpbenchError(f"--map {spec!r}: unknown option {item!r} (known: half_width=M)")
        try:
            out[key] = float(value)
        except ValueError:
            raise MpbenchError(
                f"--map {spec!r}: half_width must be a number, got {value!r}"
            ) from None
        if not out[key] > 0:
            raise MpbenchError(f"--map {spec!r}: half_width must be positive, got {value}")
    return out


def _backend(spec: str, cache_dir: Path | None) -> MapSet:
    scheme, _, rest = spec.partition(":")
    if scheme not in SCHEMES or not rest:
        raise MpbenchError(
            f"--map {spec!r}: give auto, none, or osm:DIR, av1:DIR, av2:PATH (joined by +)"
        )
    path, _, opts = rest.partition(",")
    if scheme == "osm":
        from mpbench.maps.osm import DEFAULT_HALF_WIDTH_M, list_osm_graphs, load_osm_map

        hw = _options(spec, opts).get("half_width", DEFAULT_HALF_WIDTH_M)
        maps = [
            _cached_map(f, f"osm hw={hw} lines", lambda f=f: load_osm_map(f, hw), cache_dir)
            for f in list_osm_graphs(Path(path))
        ]
    elif opts:
        raise MpbenchError(f"--map {spec!r}: {scheme} maps take no options")
    elif scheme == "av1":
        from mpbench.maps.av1 import load_av1_maps

        maps = list(load_av1_maps(Path(path)).values())
    else:
        from mpbench.maps.av2 import list_av2_maps

        maps = [_av2_map(str(f), "unknown") for f in list_av2_maps(Path(path))]
    return MapSet(spec, maps)


def _cached_map(path: Path, what: str, build, cache_dir: Path | None) -> DrivableMap:
    """A rasterised map and its centre lines from the disk cache (the raster bit-packed, the
    lines as their points end to end and each line's length), keyed by its file's contents and
    the settings `what`; built and saved on a miss."""
    digest = hashlib.sha1(Path(path).read_bytes()).hexdigest()
    file = (cache_dir or default_cache_dir()) / f"map-{cache_key('map', what, digest)}.npz"
    try:
        with np.load(file, allow_pickle=False) as z:
            raster = np.unpackbits(z["bits"], count=int(np.prod(z["shape"]))).reshape(z["shape"])
            cuts = np.cumsum(z["line_lengths"])[:-1]
            lines = np.split(z["line_points"], cuts) if len(z["line_lengths"]) else []
            return DrivableMap(
                city=str(z["city"]),
                raster=raster.astype(bool),
                city_to_pixel=z["city_to_pixel"],
                source=str(z["source"]),
                centerlines=tuple(lines),
            )
    except (OSError, ValueError, KeyError):
        pass
    m = build()
    atomic_write(
        file,
        lambda f: np.savez(
            f,
            bits=np.packbits(m.raster),
            shape=np.array(m.shape),
            city=m.city,
            city_to_pixel=m.city_to_pixel,
            source=m.source,
            line_points=np.concatenate(m.centerlines or [np.empty((0, 2))]),
            line_lengths=np.array([len(c) for c in m.centerlines], np.int64),
        ),
    )
    return m


def open_maps(spec: str, cache_dir: Path | None = None):
    """The map provider for a `--map` value; it has `lookup(scene) -> MapLookup`."""
    if spec == "auto":
        return AutoMaps()
    if spec == "none":
        return NoMaps()
    parts = [_backend(s, cache_dir) for s in spec.split("+")]
    return parts[0] if len(parts) == 1 else FirstOf(spec, parts)
