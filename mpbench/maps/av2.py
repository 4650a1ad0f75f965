"""Argoverse 2 map archives: one `log_map_archive_*.json` -> one `DrivableMap`.

The archive holds `drivable_areas` (id -> {"area_boundary": [{"x", "y", "z"}, ...]}, polygons in
the city frame, first vertex repeated last) and `lane_segments` (id -> {"left_lane_boundary",
"right_lane_boundary", ...}). The drivable polygons are rasterised over their bounds plus a margin;
each lane segment gives a centre line: its own `centerline` where the file has one (the motion-
forecasting scenario maps do), else the midpoint line av2-api builds (both boundaries resampled to
`NUM_CENTERLINE_POINTS` points equally spaced along their 3-D arc length, then averaged; the
sensor-log maps carry no `centerline`). Bad files fail as one-line `DataError`s.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from mpbench.core.errors import DataError
from mpbench.maps.cities import city_code
from mpbench.maps.raster import DrivableMap
from mpbench.maps.rasterize import burn_polygons

RESOLUTION_M = 0.5  #: default metres per pixel of the drivable raster
MARGIN_M = 5.0  #: non-drivable border around the drivable areas' bounds, metres
NUM_CENTERLINE_POINTS = 10  #: av2-api's NUM_CENTERLINE_INTERP_PTS
MAX_PIXELS = 100_000_000  #: a larger raster means a broken file (a 5 km x 5 km map at 0.5 m)
MAP_GLOB = "log_map_archive_*.json"
UNKNOWN_CITY = city_code("unknown")  #: a map whose city neither its name nor the caller gives
#: Sensor-log map names carry the city: `log_map_archive_<log id>____MIA_city_47894.json`.
_CITY_IN_NAME = re.compile(r"____([A-Za-z]{3})_city_\d+\.json$")


def list_av2_maps(path: Path) -> list[Path]:
    """`path` if it is a file, else every `log_map_archive_*.json` below the folder, sorted."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise DataError(str(path), "missing path", "no such file or folder")
    files = sorted(p for p in path.rglob(MAP_GLOB) if p.is_file())
    if not files:
        raise DataError(str(path), "no map files", f"no {MAP_GLOB} file in the folder")
    return files


def map_city(path: Path, city: str | None = None) -> str:
    """The city code in a sensor-log map's file name, else `city` as a code, else unknown."""
    hit = _CITY_IN_NAME.search(Path(path).name)
    if hit:
        return hit.group(1).upper()
    return city_code(city) if city else UNKNOWN_CITY


def load_av2_map(
    path: Path, city: str | None = None, resolution: float = RESOLUTION_M
) -> DrivableMap:
    """One map archive -> its drivable raster (`resolution` m per pixel) and centre lines.

    The city comes from the file name where it carries one (sensor-log maps), else from `city`
    (e.g. the scenario's, "austin" -> "ATX"), else it is `UNKNOWN_CITY`.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise DataError(str(path), "unreadable file", f"cannot read ({e.strerror or e})") from None
    return parse_av2_map(str(path), data, map_city(path, city), resolution)


def parse_av2_map(
    name: str, data: bytes, city: str, resolution: float = RESOLUTION_M
) -> DrivableMap:
    """A map archive's bytes -> a `DrivableMap` of `city`; `name` is for errors and `source`."""
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ValueError(f"resolution must be a positive number of metres, got {resolution}")
    try:
        archive = json.loads(data)
    except (ValueError, RecursionError) as e:  # JSONDecodeError and UnicodeDecodeError
        raise DataError(name, "corrupt map JSON", f"not valid JSON ({_brief(e)})") from None
    if not isinstance(archive, dict):
        raise DataError(name, "bad map format", f"a JSON {_kind(archive)}, not an object")
    polygons = _drivable_polygons(name, archive)
    lines = _centerlines(name, archive)
    if not polygons:
        raise DataError(name, "empty map", "no drivable area with 3 or more vertices")

    xy = np.concatenate(polygons)
    lo, hi = xy.min(axis=0) - MARGIN_M, xy.max(axis=0) + MARGIN_M
    n_pixels = float(np.prod(np.ceil((hi - lo) / resolution)))
    if n_pixels > MAX_PIXELS:
        w, h = hi - lo
        raise DataError(
            name,
            "map too large",
            f"drivable areas span {w:.0f} m x {h:.0f} m: {n_pixels:.3g} pixels at "
            f"{resolution} m (limit {MAX_PIXELS:.3g})",
        )
    m = DrivableMap.empty(
        city,
        (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
        resolution,
        centerlines=tuple(lines),
        source=f"av2:{name}",
    )
    burn_polygons(m, polygons)
    return m


def _drivable_polygons(name: str, archive: dict) -> list[np.ndarray]:
    """(N_i, 2) city-frame vertices of each drivable area with at least three."""
    areas = _layer(name, archive, "drivable_areas", required=True)
    out = []
    for key, area in areas.items():
        what = f"drivable area {key}"
        if not isinstance(area, dict) or "area_boundary" not in area:
            raise DataError(name, "bad map format", f"{what} has no area_boundary")
        ring = _points(name, what, area["area_boundary"])[:, :2]
        if len(ring) >= 3:
            out.append(ring)
    return out


def _centerlines(name: str, archive: dict) -> list[np.ndarray]:
    """(N_i, 2) centre line of each lane segment: the file's own, else the boundaries' midline."""
    out = []
    for key, seg in _layer(name, archive, "lane_segments", required=False).items():
        what = f"lane segment {key}"
        if not isinstance(seg, dict):
            raise DataError(name, "bad map format", f"{what} is a {_kind(seg)}, not an object")
        if seg.get("centerline") is not None:
            line = _points(name, f"{what} centerline", seg["centerline"])[:, :2]
        else:
            missing = [k for k in ("left_lane_boundary", "right_lane_boundary") if k not in seg]
            if missing:
                raise DataError(
                    name, "bad map format", f"{what} has no centerline and no {missing[0]}"
                )
            left = _points(name, f"{what} left_lane_boundary", seg["left_lane_boundary"])
            right = _points(name, f"{what} right_lane_boundary", seg["right_lane_boundary"])
            if not len(left) or not len(right):
                raise DataError(name, "bad map format", f"{what} has an empty lane boundary")
            line = midpoint_line(left, right)
        if len(line) >= 2:
            out.append(np.ascontiguousarray(line, np.float64))
    return out


def _layer(name: str, archive: dict, key: str, *, required: bool) -> dict:
    if key not in archive:
        if required:
            raise DataError(name, "bad map format", f"no {key} in the map archive")
        return {}
    layer = archive[key]
    if not isinstance(layer, dict):
        raise DataError(
            name, "bad map format", f"{key} is a JSON {_kind(layer)}, not an object of id -> item"
        )
    return layer


def _points(name: str, what: str, value) -> np.ndarray:
    """A JSON list of {"x", "y"[, "z"]} numbers -> (N, 3) float64 (z 0 where absent)."""
    if not isinstance(value, list):
        raise DataError(name, "bad map format", f"{what} is a JSON {_kind(value)}, not a list")
    out = np.empty((len(value), 3))
    for i, p in enumerate(value):
        if not isinstance(p, dict) or "x" not in p or "y" not in p:
            raise DataError(name, "bad map format", f"{what} point {i} is not an {{x, y}} object")
        xyz = (p["x"], p["y"], p.get("z", 0.0))
        # bool is an int subclass, and numpy would turn numeric strings into floats: check types
        if any(type(c) not in (int, float) for c in xyz):
            raise DataError(
                name, "bad coordinate", f"{what} point {i} has a non-numeric coordinate {p!r:.80}"
            )
        out[i] = xyz
    if not np.isfinite(out).all():
        raise DataError(name, "bad coordinate", f"{what} has a NaN or infinite coordinate")
    return out


def midpoint_line(
    left: np.ndarray, right: np.ndarray, n: int = NUM_CENTERLINE_POINTS
) -> np.ndarray:
    """(n, 2) centre line of a lane between boundaries `left` (M, D) and `right` (N, D), D 2 or 3.

    As av2-api's `compute_midpoint_line`: both boundaries resampled to `n` points equally spaced
    in (D-dimensional) arc length, then averaged; a one-point boundary is a cul-de-sac, pivoted
    around (max(M, N) points). Returns the x, y columns.
    """
    if len(left) == 1:
        return ((left + right) / 2.0)[:, :2]
    if len(right) == 1:
        return ((left + right) / 2.0)[:, :2]
    return ((resample_polyline(left, n) + resample_polyline(right, n)) / 2.0)[:, :2]


def resample_polyline(points: np.ndarray, n: int) -> np.ndarray:
    """`n` points equally spaced in arc length along the polyline `points` (N, D), ends kept.

    av2-api's `interp_arc` (chordal parametrisation), except that repeated consecutive points are
    dropped first (there it divides by a zero chord length and returns NaN).
    """
    pts = np.asarray(points, np.float64)
    keep = np.ones(len(pts), bool)
    keep[1:] = np.any(np.diff(pts, axis=0) != 0, axis=1)
    pts = pts[keep]
    if len(pts) == 1:
        return np.repeat(pts, n, axis=0)
    chord = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    chord = chord / chord.sum()
    cum = np.concatenate([[0.0], np.cumsum(chord)])
    t = np.linspace(0.0, 1.0, n)
    seg = np.clip(np.searchsorted(cum, t, side="right") - 1, 0, len(chord) - 1)
    s = (t - cum[seg]) / chord[seg]
    return pts[seg] + (pts[seg + 1] - pts[seg]) * s[:, None]


def _kind(value) -> str:
    return {dict: "object", list: "array", str: "string", bool: "boolean"}.get(
        type(value), "number" if isinstance(value, int | float) else "null"
    )


def _brief(e: Exception) -> str:
    return (str(e).strip().splitlines() or [type(e).__name__])[0]
