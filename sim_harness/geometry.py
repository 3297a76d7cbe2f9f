"""Small 2-D geometry helpers on numpy arrays: footprints, convex-polygon overlap (SAT).

Polygons are (n, 2) float arrays of vertices in counter-clockwise order, world frame [m].
"""

from __future__ import annotations

import math

import numpy as np


def rect_footprint(x_m: float, y_m: float, yaw_rad: float, length_m: float, width_m: float) -> np.ndarray:
    """Corners (4, 2), CCW, of a ``length x width`` rectangle centred at (x, y), rotated by yaw."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    hl, hw = 0.5 * length_m, 0.5 * width_m
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x_m, y_m])


def circle_footprint(x_m: float, y_m: float, radius_m: float, sides: int = 16) -> np.ndarray:
    """A regular polygon (sides, 2), CCW, circumscribing the circle (so it contains it)."""
    a = 2 * math.pi * np.arange(sides) / sides
    r = radius_m / math.cos(math.pi / sides)
    return np.stack([x_m + r * np.cos(a), y_m + r * np.sin(a)], axis=1)


def wall_footprint(start_m: tuple[float, float], end_m: tuple[float, float], thickness_m: float) -> np.ndarray:
    """Footprint (4, 2) of a wall: its centre line ``start -> end`` widened by ``thickness``."""
    (x0, y0), (x1, y1) = start_m, end_m
    length = math.hypot(x1 - x0, y1 - y0)
    return rect_footprint(0.5 * (x0 + x1), 0.5 * (y0 + y1), math.atan2(y1 - y0, x1 - x0),
                          length, thickness_m)


def _axes(poly: np.ndarray) -> np.ndarray:
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    norm = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals[norm[:, 0] > 1e-12] / norm[norm[:, 0] > 1e-12]


def convex_overlap(a: np.ndarray, b: np.ndarray, margin_m: float = 0.0) -> bool:
    """True if convex polygons ``a`` and ``b`` intersect (separating axis theorem).

    ``margin_m`` > 0 also reports polygons closer than the margin as overlapping.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    for axis in np.concatenate([_axes(a), _axes(b)]):
        pa, pb = a @ axis, b @ axis
        if pa.max() + margin_m < pb.min() or pb.max() + margin_m < pa.min():
            return False
    return True


def points_in_convex(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Boolean mask of the (n, 2) points inside (or on) the CCW convex polygon."""
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    inside = np.ones(len(pts), dtype=bool)
    for p, q in zip(poly, np.roll(poly, -1, axis=0)):
        e = q - p
        inside &= (e[0] * (pts[:, 1] - p[1]) - e[1] * (pts[:, 0] - p[0])) >= -1e-9
    return inside


def polygon_area(poly: np.ndarray) -> float:
    """Area of a simple polygon [m^2] (shoelace)."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Angle wrapped into [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
