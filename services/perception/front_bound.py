"""Lemma 1 across the vertical beam gap: how far toward the sensor an obstacle can begin.

Lemma 1's inflation zeta_r = d * (angular step) bounds the gap between neighbouring samples
on a surface facing the sensor. Along a near-horizontal surface (the top of a low box hit by
one ring) the gap between two rings is not d * dEl but grows like d / tan(grazing angle):
the ring below may pass in front of the obstacle and meet the ground metres short of it, so
the obstacle's front can lie anywhere between that ground return and the first ring that
hit it, and hull(P(O) cup O^p) + zeta_h does not contain it.

The bound used here, for an obstacle that is a vertical prism (a convex footprint, extruded
from the ground to its top H, at least the height of every return on it). Take the column
of a return o at horizontal distance d, returned by beam c, and the beam b next below c in
that column, returned at horizontal range r_b. If the obstacle's front in this column is at
x_f < d, beam c passed over it there, so c is above H at x_f: c descends (a rising beam is
below o's height, so below H, at every x < d). Then b, below c, either hits the front face
(r_b <= x_f) or passes over the front edge and meets the obstacle's top, an obstacle return
of the same object nearer than d, whose own beam below bounds the front in turn. Per object
(through its lowest return in the column, which must be in the same group of points) the
front is at least r_b from the sensor, and the candidate point at range r_b on o's ray makes
the hull contain the footprint's near part (zeta_r still covers the columns either side).
Since c is highest in [r_b, d) at r_b, it cannot pass over the obstacle there if
z_c(r_b) <= the height of a taller return on the same face: then no candidate is needed
(front_candidates), which keeps two rings on a vertical face from reaching back.

Where beam b was stopped by something above zeta^z (another object X in front), the stretch
of b's ray behind X down to the ground, out to b's ground reach G_b = z_s / tan(-phi_b), is
X's shadow, which X's own area holds (the oblique projection of X's return on b ends at
G_b, and the area keeps the farthest projection of every column); only what lies beyond
G_b is o's to hold, so the bound there is G_b (none if G_b >= d, or b does not descend).
Reaching for r_b instead would join o's area to X's across X's shadow. (Where X has no area
of its own, a wall pruned with the map or a reported vehicle body, the stretch is that of
the map's or the body's shadow, as before.)

The reach is where the obstacle may be, not what the source saw: Area.seen_planes keeps
the area without it, for the tests of what lies in the victim's view.

Not claimed (the area is then the paper's hull + zeta_h): where the beam next below c has no
return. A descending beam without a return is a drop-out or a return an attacker removed
(PRA), not an observation; falling back to a lower beam would be sound as well, but on the
generated suite it stretched the victim's areas over the beams a PRA removed and the
identification of PRA3 fell from 99.5 % to 14.5 % (the areas set which columns of the
neighbours are read, and what reported_pieces leaves to the victim). For the lowest channel
nothing in the scan bounds the front either: the sensor's blind zone under its lowest beam
is outside Lemma 1's claim, here as in the paper.
"""

from __future__ import annotations

import numpy as np

from proto.scan import SensorModel


def front_range_bound(ranges_m: np.ndarray, sensor: SensorModel, column_start: int, channel: np.ndarray,
                       column: np.ndarray, sensor_z_m: float, zeta_z_m: float) -> np.ndarray:
    """The front bound per point (module docstring): from the beam b next below the point's
    beam (by elevation) in the same column, returned at horizontal range r_b and height z_b:
    r_b if z_b <= zeta^z (the ground, or what reads as ground), else b's ground reach G_b
    (+inf for a beam that does not descend); +inf where b has no return or there is no b.

    ``ranges_m`` is the (channels x width) image the points came from, its first column the
    full-scan column ``column_start``; ``channel``/``column`` each point's beam (full-scan
    column; -1 for off-grid points, which get +inf); ``sensor_z_m`` the sensor's height.
    """
    r = np.asarray(ranges_m)
    ch = np.asarray(channel, dtype=np.intp)
    col = np.asarray(column, dtype=np.intp)
    out = np.full(ch.shape[0], np.inf)
    if r.ndim != 2 or r.shape[1] == 0 or ch.size == 0:
        return out
    el = np.asarray(sensor.elevation_rad, dtype=np.float64)
    order = np.argsort(el, kind="stable")  # rank k = k-th lowest beam
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    w = (col - column_start) % sensor.columns
    on = (ch >= 0) & (col >= 0) & (w < r.shape[1])
    on[on] = rank[ch[on]] > 0
    b = order[rank[ch[on]] - 1]                      # the beam next below, per point
    rb = r[b, w[on]].astype(np.float64)
    eb = el[b]
    valid = (rb > 0) & (rb <= sensor.max_range_m)     # NaN compares False: no return
    with np.errstate(invalid="ignore", divide="ignore"):
        low = sensor_z_m + rb * np.sin(eb) <= zeta_z_m
        reach = np.where(eb < 0, sensor_z_m / np.tan(-eb), np.inf)
        out[on] = np.where(valid, np.where(low, rb * np.cos(eb), reach), np.inf)
    return out


def front_of(front_m: np.ndarray | None, idx: np.ndarray) -> np.ndarray | None:
    """The bounds (front_range_bound) of the points ``idx`` of a perception, or None if it has none."""
    return None if front_m is None else front_m[idx]


def front_candidates(points_m: np.ndarray, front_m: np.ndarray, sensor_xyz: np.ndarray, zeta_h_m: float,
                     columns: np.ndarray | None = None) -> np.ndarray:
    """The hull candidates of the vertical gap (module docstring): for every point o at
    horizontal distance d whose bound r_b (front_range_bound) is nearer than d - zeta_h, the
    point at range r_b on o's ray (x, y), unless o's beam c could not have passed over the
    obstacle anywhere in [r_b, d):

    - the front is nearer than d only if c passes over the obstacle there, i.e. c is above
      its top H there; a rising beam (o above the sensor) is below o's height, so below H,
      at every x < d: no candidate;
    - a descending beam is highest at r_b, where it is at z_c(r_b) = z_s + r_b (z_o - z_s) / d;
      if that is at most the height z_ref of a taller return on the same face (same column,
      within 2 zeta_h of d: the obstacle is at least that tall), it cannot pass over: no
      candidate. ``columns`` (each point's full-scan column, -1 off-grid) finds those
      returns; without it z_ref is o's own height.

    Points with d - r_b <= zeta_h need none: the inflation by zeta_h around o already covers
    that stretch of the ray."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    lo = np.asarray(front_m, dtype=np.float64)
    s = np.asarray(sensor_xyz, dtype=np.float64)
    dxy = p[:, :2] - s[:2]
    d = np.hypot(dxy[:, 0], dxy[:, 1])
    m = (lo < d - zeta_h_m) & (p[:, 2] < s[2])
    if not m.any():
        return np.zeros((0, 2))
    k = np.flatnonzero(m)
    z_ref = p[k, 2]
    if columns is not None:
        col = np.asarray(columns)
        face = (col[None, :] == col[k, None]) & (col[k, None] >= 0) & (np.abs(d[None, :] - d[k, None]) <= 2 * zeta_h_m)
        z_ref = np.maximum(z_ref, np.where(face, p[None, :, 2], -np.inf).max(axis=1))
    z_c = s[2] + lo[k] * (p[k, 2] - s[2]) / d[k]
    k = k[z_c > z_ref]
    return s[:2] + dxy[k] * (lo[k] / d[k])[:, None]
