"""The one map type: a binary drivable-area raster with a city-frame -> pixel transform.

Every backend (Argoverse 1 rasters, Argoverse 2 polygons, OpenStreetMap road graphs, the synthetic
world) produces a `DrivableMap`, so the goal points and metrics downstream never see a file format.
Pixels follow the image convention: column u grows with the first pixel axis, row v with the
second; `raster[v, u]`. A point (x, y) in the city frame falls in pixel
`floor(city_to_pixel @ [x, y, 1])`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class DrivableMap:
    """raster: (H, W) bool, True where drivable; city_to_pixel: (3, 3) float64 affine.

    centerlines: lane centre lines, each (N_i, 2) float64 metres, city frame; empty where the
    source has none (OpenStreetMap, Argoverse 1 rasters without their vector map).
    """

    city: str
    raster: np.ndarray
    city_to_pixel: np.ndarray
    centerlines: tuple[np.ndarray, ...] = ()
    source: str = ""  #: where it came from, for reports: "osm:DIR (half-width 5 m)"
    _pixel_to_city: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.raster.ndim != 2:
            raise ValueError(f"a drivable raster is 2-D, got shape {self.raster.shape}")
        object.__setattr__(self, "raster", np.asarray(self.raster, bool))
        m = np.asarray(self.city_to_pixel, np.float64)
        object.__setattr__(self, "city_to_pixel", m)
        object.__setattr__(self, "_pixel_to_city", np.linalg.inv(m))

    @classmethod
    def empty(
        cls, city: str, bounds: tuple[float, float, float, float], resolution: float, **kw
    ) -> DrivableMap:
        """An all-false raster over `bounds` = (xmin, ymin, xmax, ymax) metres at `resolution`
        metres per pixel, axis-aligned: u along +x from xmin, v along +y from ymin."""
        if resolution <= 0:
            raise ValueError(f"resolution must be positive, got {resolution}")
        xmin, ymin, xmax, ymax = bounds
        w = max(1, int(np.ceil((xmax - xmin) / resolution)))
        h = max(1, int(np.ceil((ymax - ymin) / resolution)))
        s = 1.0 / resolution
        m = np.array([[s, 0.0, -xmin * s], [0.0, s, -ymin * s], [0.0, 0.0, 1.0]])
        return cls(city=city, raster=np.zeros((h, w), bool), city_to_pixel=m, **kw)

    @property
    def shape(self) -> tuple[int, int]:
        return self.raster.shape

    @property
    def resolution(self) -> float:
        """Metres per pixel (the mean of the two axes' scales)."""
        return float(1.0 / np.sqrt(abs(np.linalg.det(self.city_to_pixel[:2, :2]))))

    def to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """City-frame points (..., 2) -> continuous pixel coordinates (..., 2) as (u, v)."""
        xy = np.asarray(xy, np.float64)
        return xy @ self.city_to_pixel[:2, :2].T + self.city_to_pixel[:2, 2]

    def to_city(self, uv: np.ndarray) -> np.ndarray:
        """Continuous pixel coordinates (..., 2) -> city-frame points (..., 2)."""
        uv = np.asarray(uv, np.float64)
        return uv @ self._pixel_to_city[:2, :2].T + self._pixel_to_city[:2, 2]

    def pixel_centres(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """City-frame centres (N, 2) of pixels (rows[i], cols[i])."""
        return self.to_city(np.stack([cols + 0.5, rows + 0.5], axis=-1))

    def _pixels(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integer pixel coordinates (..., 2) as float, and (...) bool for those on the raster.
        NaN and infinite points are off it (quietly: inf * 0 in the transform is NaN)."""
        with np.errstate(invalid="ignore"):
            uv = np.floor(self.to_pixel(xy))
            h, w = self.raster.shape
            on = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
        return uv, on

    def covers(self, xy: np.ndarray) -> np.ndarray:
        """(...) bool: the points fall on the raster (drivable or not). NaN points do not."""
        return self._pixels(xy)[1]

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(...) bool: the points are on drivable pixels; off the raster or NaN -> False."""
        uv, inside = self._pixels(xy)
        out = np.zeros(inside.shape, bool)
        u = uv[..., 0][inside].astype(np.int64)
        v = uv[..., 1][inside].astype(np.int64)
        out[inside] = self.raster[v, u]
        return out

    def crop(self, centre: np.ndarray, radius: float) -> DrivableMap:
        """The part of the map within `radius` metres (a square) of `centre` (2,), city frame.

        Same resolution and transform convention; a centre line keeps its runs of points inside
        the square, each run a line of its own. Parts off the raster are non-drivable.
        """
        c = np.asarray(centre, np.float64)
        corners = c + radius * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
        uv = self.to_pixel(corners)
        u0, v0 = np.floor(uv.min(axis=0)).astype(np.int64)
        u1, v1 = np.ceil(uv.max(axis=0)).astype(np.int64)
        h, w = self.raster.shape
        sub = np.zeros((v1 - v0, u1 - u0), bool)
        su0, sv0, su1, sv1 = max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)
        if su1 > su0 and sv1 > sv0:
            sub[sv0 - v0 : sv1 - v0, su0 - u0 : su1 - u0] = self.raster[sv0:sv1, su0:su1]
        shift = np.array([[1.0, 0.0, -u0], [0.0, 1.0, -v0], [0.0, 0.0, 1.0]])
        lines = []
        for line in self.centerlines:
            keep = np.all(np.abs(line - c) <= radius, axis=1)
            # split where the line leaves the square, so no segment jumps across a gap
            edges = np.flatnonzero(np.diff(np.concatenate([[0], keep.astype(np.int8), [0]])))
            for start, stop in zip(edges[::2], edges[1::2], strict=True):
                if stop - start >= 2:
                    lines.append(line[start:stop])
        return DrivableMap(
            city=self.city,
            raster=sub,
            city_to_pixel=shift @ self.city_to_pixel,
            centerlines=tuple(lines),
            source=self.source,
        )

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) city frame of the raster's extent."""
        h, w = self.raster.shape
        corners = self.to_city(np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64))
        (xmin, ymin), (xmax, ymax) = corners.min(axis=0), corners.max(axis=0)
        return float(xmin), float(ymin), float(xmax), float(ymax)

    def drivable_share(self) -> float:
        return float(self.raster.mean()) if self.raster.size else 0.0
