"""Pruning of O(x, S): default-map infrastructure and ground removal (paper section 4.A)."""

from __future__ import annotations

import numpy as np

from proto.sim import SimMap
from services.perception.occupied_area import point_bound


def ground_mask(points_m: np.ndarray, zeta_z_m: float) -> np.ndarray:
    """Ground points of O(x, S): o^z <= zeta^z (the paper's altitude test)."""
    return points_m[:, 2] <= zeta_z_m


def wall_footprint(w) -> np.ndarray:  # noqa: ANN001
    """A default-map wall's footprint: the rectangle around its centre line, CCW."""
    s, e = np.asarray(w.start_m, float), np.asarray(w.end_m, float)
    d = (e - s) / np.linalg.norm(e - s)
    n = np.array([-d[1], d[0]]) * (0.5 * w.thickness_m)
    return np.array([s - n, e - n, e + n, s + n])


def map_margin(points_m: np.ndarray, sensor_xyz: np.ndarray, sensor, base_m: float, k_sigma: float) -> np.ndarray:
    """Per point, how far off a wall a return of the wall may land in the world frame: the map
    margin and zeta_n plus the stated pose bound at the point's distance, k (sigma_pos +
    sigma_yaw d): the scan is placed on the map with the vehicle's own (uncertain) pose."""
    return base_m + point_bound(points_m, sensor_xyz, sensor, k_sigma)


def map_mask(points_m: np.ndarray, static_map: SimMap | None, margin_m: float | np.ndarray) -> np.ndarray:
    """Points of O(x, S) on the default map's walls (within thickness/2 + margin, below the top);
    ``margin_m`` may be per point (:func:`map_margin`).

    Each wall is tested in its own coordinates (along u, across v of its centre line): a
    point within half + margin of the segment has |v| <= half and u in [-half, L + half];
    that band is all the per-point work, and only band points off the segment's ends
    (u < 0 or u > L) or within 1e-9 m of its border get the segment-distance test as before
    (so every point is classified as by that test).
    """
    out = np.zeros(points_m.shape[0], dtype=bool)
    if static_map is None or not static_map.walls or points_m.shape[0] == 0:
        return out
    x = points_m[:, 0]
    y = points_m[:, 1]
    z = points_m[:, 2]
    mg = np.broadcast_to(np.asarray(margin_m, dtype=np.float64), (points_m.shape[0],))
    for w in static_map.walls:
        p0 = np.asarray(w.start_m, dtype=np.float64)
        d = np.asarray(w.end_m, dtype=np.float64) - p0
        half_all = 0.5 * w.thickness_m + mg
        length = float(np.hypot(d[0], d[1]))
        if length <= 0.0:
            ux, uy = 1.0, 0.0
        else:
            ux, uy = float(d[0]) / length, float(d[1]) / length
        qx = x - p0[0]
        qy = y - p0[1]
        v = qx * uy - qy * ux
        # slack of 1e-9 m: the exact test below decides every point near the border
        band = np.abs(v) <= half_all + 1e-9
        cand = np.nonzero(band)[0]
        if cand.size == 0:
            continue
        half = half_all[cand]
        u = qx[cand] * ux + qy[cand] * uy
        keep = (u >= -half - 1e-9) & (u <= length + half + 1e-9) & (z[cand] <= w.height_m + mg[cand])
        cand = cand[keep]
        if cand.size == 0:
            continue
        half = half[keep]
        uc, vc = u[keep], np.abs(v[cand])
        # clearly on the wall: over the segment and well inside the band (the segment
        # distance is |v| there, up to rounding far below the 1e-9 m slack)
        sure = (uc >= 0.0) & (uc <= length) & (vc <= half - 1e-9)
        out[cand[sure]] = True
        cand, half = cand[~sure], half[~sure]
        if cand.size == 0:
            continue
        q = np.stack([qx[cand], qy[cand]], axis=1)
        dd = float(d @ d)
        t = np.clip(q @ d / dd, 0.0, 1.0) if dd > 0 else np.zeros(cand.size)
        dist = np.linalg.norm(q - t[:, None] * d[None, :], axis=1)
        out[cand[dist <= half]] = True
    return out


def map_mask_bounded(points_m: np.ndarray, static_map: SimMap | None, sensor_xyz: np.ndarray, sensor,
                     base_m: float, k_sigma: float) -> np.ndarray:
    """map_mask(points_m, static_map, map_margin(points_m, sensor_xyz, sensor, base_m, k_sigma)),
    the per-point margin computed only for the points that bounds on it cannot decide.

    The margin base + zeta_n + k (sigma_pos + sigma_yaw d) lies in [m_lo, m_hi]: its values at
    d = 0 and at a bound on every point's d (each step is a monotone float operation on
    non-negative terms). Per wall, a point over the segment (0 <= u <= L) with
    |v| <= (thickness/2 + m_lo) - 1e-9 and z <= height + m_lo passes map_mask's band, end and
    "clearly on the wall" tests for its own margin: it is on the map. A point outside the
    band and ends for m_hi is outside them for its own margin: that wall never marks it. The
    others (a superset of each wall's exact segment-distance candidates of map_mask, in the
    same order) go through map_mask with their exact margins, so even its matrix products
    see the same rows; a point's mask is the OR over the walls.
    """
    n = points_m.shape[0]
    out = np.zeros(n, dtype=bool)
    if static_map is None or not static_map.walls or n == 0:
        return out
    terms = (base_m, sensor.noise_bound_m, k_sigma, sensor.pose_position_stddev_m, sensor.pose_yaw_stddev_rad)
    if not all(np.isfinite(t) and t >= 0 for t in terms):  # the bounds need non-negative terms
        return map_mask(points_m, static_map, map_margin(points_m, sensor_xyz, sensor, base_m, k_sigma))
    x, y, z = np.asarray(points_m, dtype=np.float64).T.copy()  # contiguous coordinates (the same values)

    def margin_at(d: float) -> float:  # map_margin's formula at distance d
        return base_m + (sensor.noise_bound_m + k_sigma * (sensor.pose_position_stddev_m
                                                           + sensor.pose_yaw_stddev_rad * d))

    sx, sy = float(sensor_xyz[0]), float(sensor_xyz[1])
    d_hi = float(np.hypot(max(sx - float(x.min()), float(x.max()) - sx, 0.0),
                          max(sy - float(y.min()), float(y.max()) - sy, 0.0)))
    m_lo, m_hi = margin_at(0.0), margin_at(d_hi * (1.0 + 1e-12) + 1e-12)  # slack: hypot's rounding
    need = np.zeros(n, dtype=bool)
    for w in static_map.walls:
        p0 = np.asarray(w.start_m, dtype=np.float64)
        d = np.asarray(w.end_m, dtype=np.float64) - p0
        length = float(np.hypot(d[0], d[1]))
        ux, uy = (1.0, 0.0) if length <= 0.0 else (float(d[0]) / length, float(d[1]) / length)
        qx = x - p0[0]
        qy = y - p0[1]
        v = qx * uy
        v -= qy * ux
        np.abs(v, out=v)
        u = qx * ux
        u += qy * uy
        half_hi = 0.5 * w.thickness_m + m_hi
        maybe = v <= half_hi + 1e-9
        maybe &= u >= -half_hi - 1e-9
        maybe &= u <= length + half_hi + 1e-9
        maybe &= z <= w.height_m + m_hi
        if length > 0.0:
            sure = v <= (0.5 * w.thickness_m + m_lo) - 1e-9
            sure &= u >= 0.0
            sure &= u <= length
            sure &= z <= w.height_m + m_lo
            out |= sure
            maybe &= ~sure
        need |= maybe
    idx = np.flatnonzero(need)
    if idx.size:
        rest = points_m[idx]
        out[idx] = map_mask(rest, static_map, map_margin(rest, sensor_xyz, sensor, base_m, k_sigma))
    return out
