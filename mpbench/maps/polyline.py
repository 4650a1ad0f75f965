"""Polylines of a map (lane centre lines, drivable-area boundaries) as the vector models take
them: points at a fixed spacing along each line."""

from __future__ import annotations

import numpy as np


def resample(line: np.ndarray, spacing: float) -> np.ndarray:
    """A polyline (N, 2) -> points every `spacing` metres along it, its end included."""
    seg = np.hypot(*np.diff(line, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return line[:1]
    want = np.append(np.arange(0.0, s[-1], spacing), s[-1])
    return np.stack([np.interp(want, s, line[:, 0]), np.interp(want, s, line[:, 1])], -1)
