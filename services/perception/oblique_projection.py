"""Oblique projections O^p_k(x, S) and vertical projections P(.) (paper section 4.A)."""

from __future__ import annotations

import numpy as np


def vertical_projection(points_m: np.ndarray) -> np.ndarray:
    """P(O): projection of 3-D points onto the x-y plane."""
    return np.asarray(points_m, dtype=np.float64)[:, :2]


def oblique_projection(points_m: np.ndarray, sensor_xyz: np.ndarray, max_range_m: float) -> np.ndarray:
    """O^p_k(x, S): where the ray from the sensor through each point meets the ground z = 0.

    A point at or above the sensor height never meets the ground; its shadow is capped at
    the LiDAR's maximum range ``max_range_m`` along the same azimuth, as is any shadow that
    would land farther than that (nothing beyond max range is ever seen). A point right
    below/above the sensor (no horizontal direction) projects onto itself.
    """
    p = np.asarray(points_m, dtype=np.float64)
    s = np.asarray(sensor_xyz, dtype=np.float64)
    h = s[2]
    dxy = p[:, :2] - s[None, :2]
    d = np.hypot(dxy[:, 0], dxy[:, 1])
    drop = h - p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(drop > 1e-9, h / drop, np.inf)
    reach = np.minimum(d * scale, np.maximum(max_range_m, d))
    with np.errstate(divide="ignore", invalid="ignore"):
        unit = np.where(d[:, None] > 1e-9, dxy / d[:, None], 0.0)
    return s[None, :2] + unit * np.where(d > 1e-9, reach, 0.0)[:, None] + np.where(d[:, None] > 1e-9, 0.0, dxy)
