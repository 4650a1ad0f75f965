"""Burning geometry into a drivable raster: polygons (Argoverse 2) and buffered centre lines
(OpenStreetMap roads, the synthetic world's lanes). A pixel is drivable when its centre is."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import shapely

from mpbench.maps.raster import DrivableMap


def _window(m: DrivableMap, xy: np.ndarray, pad: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Rows and columns (each 1-D) of the pixels around points `xy` (N, 2), `pad` metres wide."""
    h, w = m.shape
    ext = np.array([[-pad, -pad], [pad, -pad], [pad, pad], [-pad, pad]])
    uv = m.to_pixel((xy[:, None, :] + ext[None]).reshape(-1, 2))
    u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(np.int64), 0)
    u1 = min(int(np.ceil(uv[:, 0].max())), w)
    v1 = min(int(np.ceil(uv[:, 1].max())), h)
    if u1 <= u0 or v1 <= v0:
        return None
    return np.arange(v0, v1), np.arange(u0, u1)


def burn_polygons(m: DrivableMap, polygons: Iterable[np.ndarray]) -> None:
    """Mark the pixels whose centres lie in any polygon (each (N, 2) city-frame vertices)."""
    for ring in polygons:
        if len(ring) < 3:
            continue
        win = _window(m, ring, 0.0)
        if win is None:
            continue
        rows, cols = win
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        centres = m.pixel_centres(rr.ravel(), cc.ravel())
        poly = shapely.Polygon(ring)
        if not poly.is_valid:
            poly = shapely.make_valid(poly)
        shapely.prepare(poly)
        inside = shapely.contains_xy(poly, centres[:, 0], centres[:, 1]).reshape(rr.shape)
        m.raster[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1] |= inside


def burn_segments(m: DrivableMap, segments: np.ndarray, half_width: float) -> None:
    """Mark the pixels whose centres lie within `half_width` metres of a segment.

    segments: (S, 2, 2) float64, city frame: segment i runs from segments[i, 0] to segments[i, 1].
    """
    if half_width <= 0:
        raise ValueError(f"half-width must be positive, got {half_width} m")
    for a, b in np.asarray(segments, np.float64):
        win = _window(m, np.stack([a, b]), half_width)
        if win is None:
            continue
        rows, cols = win
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        p = m.pixel_centres(rr.ravel(), cc.ravel())
        d = b - a
        L2 = float(d @ d)
        t = np.clip(((p - a) @ d) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(p))
        dist2 = ((a + t[:, None] * d - p) ** 2).sum(axis=1)
        near = (dist2 <= half_width * half_width).reshape(rr.shape)
        m.raster[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1] |= near


def polyline_segments(lines: Iterable[np.ndarray]) -> np.ndarray:
    """Consecutive point pairs of polylines (each (N, 2)) as (S, 2, 2) segments."""
    segs = [np.stack([ln[:-1], ln[1:]], axis=1) for ln in lines if len(ln) >= 2]
    return np.concatenate(segs) if segs else np.zeros((0, 2, 2))
