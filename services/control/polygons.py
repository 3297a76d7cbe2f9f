"""Unsafe polygons as half-planes, the barrier hbar, and the ego-footprint inflation.

Sign convention (paper sec. 4.B/4.C): a convex polygon is the intersection of the
half-planes h_l(s) <= 0 with h_l(s) = a_l . s + b_l, a_l the unit outward normal of
face l. hbar(s) = max_l h_l(s) is then <= 0 inside and > 0 outside, so the safe set of a
polygon is {s : hbar(s) >= 0} and, because |a_l| = 1, hbar(s) is the distance to the
farthest face line (equal to the Euclidean distance wherever one face is closest).

Inflation by the ego radius r replaces b_l by b_l - r: every face moves outwards by r.
The inflated polygon contains the Minkowski sum of the polygon and the disc of radius r
(its corners are sharp, not rounded), so hbar_inflated(s) >= 0 implies the disc around s
does not meet the polygon.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-9


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of (n, 2) points."""
    pts = np.unique(np.asarray(points, dtype=float).reshape(-1, 2), axis=0)
    if len(pts) < 3:
        return pts

    def chain(seq):
        out: list[np.ndarray] = []
        for p in seq:
            while len(out) >= 2 and _cross(out[-2], out[-1], p) <= _EPS:
                out.pop()
            out.append(p)
        return out

    lower, upper = chain(pts), chain(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _cross(o, a, b) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _is_convex_ccw(v: np.ndarray) -> bool:
    e = np.roll(v, -1, axis=0) - v
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    return bool(len(v) >= 3 and np.all(cross > _EPS) and np.all(np.hypot(e[:, 0], e[:, 1]) > _EPS))


def half_planes(vertices: np.ndarray, max_faces: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) with h_l(s) = a[l] . s + b[l] <= 0 inside the convex hull of ``vertices``.

    Convex CCW input (what FDII sends) is used as it is; anything else is replaced by its
    convex hull, which contains it. Fewer than three distinct points (a point or a
    segment) become a 1e-3 m box around them. More than ``max_faces`` faces are replaced
    by the ``max_faces``-sided outer polygon with uniform normals touching the hull (it
    contains the hull, so the approximation is conservative).
    """
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 2 or len(v) == 0 or not np.all(np.isfinite(v)):
        raise ValueError(f"a polygon must be a finite (n, 2) array, got shape {v.shape}")
    if not _is_convex_ccw(v):
        v = convex_hull(v)
        if len(v) < 3:
            lo, hi = v.min(axis=0) - 1e-3, v.max(axis=0) + 1e-3
            v = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    e = np.roll(v, -1, axis=0) - v
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    a = n / np.linalg.norm(n, axis=1, keepdims=True)
    if len(a) > max_faces:
        ang = 2.0 * np.pi * np.arange(max_faces) / max_faces
        a = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return a, -(v @ a.T).max(axis=0)
    return a, -np.einsum("lk,lk->l", a, v)


def inflate(b: np.ndarray, radius_m: float) -> np.ndarray:
    """Offsets of the faces moved outwards by ``radius_m`` (unit normals: b_l - r)."""
    return np.asarray(b, dtype=float) - float(radius_m)


def h(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """h_l(s) for every face l (last axis) at positions s (..., 2)."""
    return np.asarray(s, dtype=float) @ np.asarray(a).T + b


def hbar(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """hbar(s) = max_l h_l(s): >= 0 safe (outside), < 0 inside."""
    return h(a, b, s).max(axis=-1)


def regular_polygon(center: tuple[float, float], inradius_m: float, n: int,
                    phase_rad: float = 0.0) -> np.ndarray:
    """CCW vertices of a regular n-gon with the given inradius (scenes and tests)."""
    circum = inradius_m / np.cos(np.pi / n)
    ang = phase_rad + 2.0 * np.pi * np.arange(n) / n
    return np.asarray(center, dtype=float) + circum * np.stack([np.cos(ang), np.sin(ang)], axis=1)


def _point_segment_distance(p: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    d = q1 - q0
    t = 0.0 if float(d @ d) == 0.0 else float(np.clip((p - q0) @ d / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(p - (q0 + t * d)))


def _segments_intersect(p0, p1, q0, q1) -> bool:
    d1, d2 = _cross(q0, q1, p0), _cross(q0, q1, p1)
    d3, d4 = _cross(p0, p1, q0), _cross(p0, p1, q1)
    return (d1 * d2 < 0.0) and (d3 * d4 < 0.0)


def segment_distance(p0: np.ndarray, p1: np.ndarray, vertices: np.ndarray) -> float:
    """Euclidean distance from the segment [p0, p1] to the convex polygon (0 if they meet)."""
    v = convex_hull(vertices)
    a, b = half_planes(v)
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    if hbar(a, b, p0) <= 0.0 or hbar(a, b, p1) <= 0.0:
        return 0.0
    best = np.inf
    for q0, q1 in zip(v, np.roll(v, -1, axis=0)):
        if _segments_intersect(p0, p1, q0, q1):
            return 0.0
        best = min(best, _point_segment_distance(p0, q0, q1), _point_segment_distance(p1, q0, q1),
                   _point_segment_distance(q0, p0, p1), _point_segment_distance(q1, p0, p1))
    return float(best)
