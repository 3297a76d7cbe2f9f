"""Occupied areas U_jk (paper section 4.A, Lemma 1) and the inflation zeta_h."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from proto.scan import SensorModel
from services.perception.front_bound import front_candidates
from services.perception.geometry import (EMPTY, clip_convex, convex_hull, convex_hull_many, halfplanes,
                                          halfplanes_many, inflate, inflate_many, point_distance, regular_polygon)
from services.perception.oblique_projection import oblique_projection, vertical_projection
from services.perception.simplify import simplify_outer, simplify_outer_many

#: Outer simplification tolerance of the hull before inflation [m] (superset, at most this much larger).
SIMPLIFY_M = 0.01


@dataclass(frozen=True, eq=False)
class Area:
    """One convex occupied area: CCW polygon, its half-planes (a_l, b_l) and provenance.

    ``tag`` as in proto.occupied (obstacle / residual / body); ``index`` is the box or
    cluster it belongs to in the source's perception; ``inflation_m`` the zeta_h applied.
    ``seen_a_l``/``seen_b_l``: where the area reaches across the vertical beam gap
    (front_bound), the half-planes of the area without that reach: what the returns and
    their shadows occupy, the part the source has a view of (None: the whole area).
    """

    polygon_m: np.ndarray
    a_l: np.ndarray
    b_l: np.ndarray
    source_vehicle: str
    tag: str
    index: int
    inflation_m: float
    seen_a_l: np.ndarray | None = None
    seen_b_l: np.ndarray | None = None

    @property
    def seen_planes(self) -> tuple[np.ndarray, np.ndarray]:
        """(a_l, b_l) of the part of the area its source has a view of (see the class)."""
        if self.seen_a_l is None:
            return self.a_l, self.b_l
        return self.seen_a_l, self.seen_b_l

    @property
    def empty(self) -> bool:
        return self.polygon_m.shape[0] < 3


#: angular_step per sensor by id (each entry holds its sensor, so the id stays its own).
_ANGULAR_STEP: dict[int, tuple[SensorModel, float]] = {}


def angular_step(sensor: SensorModel) -> float:
    """max(azimuth step, elevation step) [rad]: the coarser angular resolution of zeta_r.

    SensorModel.elevation_step_rad sorts the channel elevations on every access; the value
    is computed once per sensor object (the same float)."""
    hit = _ANGULAR_STEP.get(id(sensor))
    if hit is not None and hit[0] is sensor:
        return hit[1]
    if len(_ANGULAR_STEP) > 256:
        _ANGULAR_STEP.clear()
    step = max(sensor.azimuth_step_rad, sensor.elevation_step_rad)
    _ANGULAR_STEP[id(sensor)] = (sensor, step)
    return step


def zeta_r(distance_m: float, sensor: SensorModel) -> float:
    """zeta_r: bound on the gap between neighbouring samples at ``distance_m`` (angular resolution)."""
    return float(distance_m) * angular_step(sensor)


def zeta_pose(distance_m: float, sensor: SensorModel, k_sigma: float) -> float:
    """Pose-uncertainty term of zeta_h for shared data: k (sigma_pos + sigma_yaw * distance)."""
    return k_sigma * (sensor.pose_position_stddev_m + sensor.pose_yaw_stddev_rad * float(distance_m))


def point_bound(points_m: np.ndarray, sensor_xyz: np.ndarray, sensor: SensorModel, k_sigma: float) -> np.ndarray:
    """Per point, the bound on where a return lands in the world frame: zeta_n plus the pose
    term k (sigma_pos + sigma_yaw d) at the point's horizontal distance d from the sensor."""
    d = np.hypot(points_m[:, 0] - sensor_xyz[0], points_m[:, 1] - sensor_xyz[1])
    return sensor.noise_bound_m + k_sigma * (sensor.pose_position_stddev_m + sensor.pose_yaw_stddev_rad * d)


def zeta_h(points_m: np.ndarray, sensor_xyz: np.ndarray, sensor: SensorModel, k_sigma: float,
           with_pose: bool = True) -> float:
    """zeta_h = zeta_n + zeta_r (+ pose term) for the points of one obstacle seen from one sensor.

    zeta_r uses the farthest horizontal distance of the obstacle's points plus their extent
    (the unseen silhouette lies at most that far out), times the coarser angular step.
    """
    p = np.asarray(points_m, dtype=np.float64)
    if p.shape[0] == 0:
        return sensor.noise_bound_m
    d = np.hypot(p[:, 0] - sensor_xyz[0], p[:, 1] - sensor_xyz[1])
    ext = float(np.hypot(*(p[:, :2].max(axis=0) - p[:, :2].min(axis=0))))
    far = float(d.max()) + ext
    z = sensor.noise_bound_m + zeta_r(far, sensor)
    if with_pose:
        z += zeta_pose(far, sensor, k_sigma)
    return z


def radial_extremes(pv: np.ndarray, po: np.ndarray, sensor_xyz: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """The points of P(O) cup O^p that can be hull vertices, using each point's beam column.

    The points of one column lie on one ray from the sensor, each point's vertical and
    oblique projections bounding a segment of it; the union of those segments is the segment
    from the nearest vertical to the farthest oblique projection, so only those two count.
    Off-grid points (column -1) are all kept.
    """
    on = columns >= 0
    idx = np.nonzero(on)[0]
    if idx.size < 16:
        return np.concatenate([pv, po])
    col = columns[idx]
    d = np.hypot(pv[idx, 0] - sensor_xyz[0], pv[idx, 1] - sensor_xyz[1])
    reach = np.hypot(po[idx, 0] - sensor_xyz[0], po[idx, 1] - sensor_xyz[1])
    near = np.lexsort((d, col))
    far = np.lexsort((-reach, col))
    cs = col[near]
    first = np.concatenate([[True], cs[1:] != cs[:-1]])
    off = np.nonzero(~on)[0]
    return np.concatenate([pv[idx[near[first]]], po[idx[far[first]]], pv[off], po[off]])


def _hull_candidates_by_column(p: np.ndarray, s: np.ndarray, max_range_m: float, columns: np.ndarray,
                               n_columns: int) -> tuple[np.ndarray, np.ndarray]:
    """(radial_extremes' candidates, horizontal distances d) without projecting every point.

    The same points in the same order as oblique_projection + radial_extremes: per beam
    column the nearest vertical projection (lowest index on ties) and the farthest oblique
    projection, the latter picked among the near-ties of the unrounded reach by the reach
    recomputed from the projected point (what radial_extremes compares). Oblique
    projections are computed only for those near-ties, with oblique_projection's formulas.
    """
    dx, dy, d, reach = _radial_reach(p, s, max_range_m)
    on = columns >= 0
    idx = np.nonzero(on)[0]
    col = columns[idx]
    dmin = np.full(n_columns, np.inf)
    np.minimum.at(dmin, col, d[idx])
    rmax = np.full(n_columns, -np.inf)
    np.maximum.at(rmax, col, reach[idx])
    near = idx[d[idx] == dmin[col]]
    near = near[np.unique(columns[near], return_index=True)[1]]
    # rounding of the projection moves the reach by a few ulps: every point within 1e-9 of
    # the column's maximum may be the one radial_extremes keeps
    far = idx[reach[idx] >= rmax[col] * (1.0 - 1e-9) - 1e-12]
    off = np.nonzero(~on)[0]

    po = _project(s, dx, dy, d, reach, far)
    rr = np.hypot(po[:, 0] - s[0], po[:, 1] - s[1])
    cf = columns[far]
    order = np.lexsort((-rr, cf))
    cs = cf[order]
    first = order[np.concatenate([[True], cs[1:] != cs[:-1]])]
    parts = [p[near, :2], po[first]]
    if off.size:
        parts += [p[off, :2], _project(s, dx, dy, d, reach, off)]
    return np.concatenate(parts), d


def occupied_area(points_m: np.ndarray, sensor_xyz: np.ndarray, sensor: SensorModel, source_vehicle: str,
                  tag: str, index: int, k_sigma: float, with_pose: bool = True,
                  extra_inflation_m: float = 0.0, columns: np.ndarray | None = None,
                  front_m: np.ndarray | None = None) -> Area:
    """U_jk: convex hull of P(O^b_k) cup O^p_k, inflated by zeta_h (Lemma 1 contains the footprint).

    The hull is first replaced by a conservative outer approximation within SIMPLIFY_M of it
    (a superset, so Lemma 1 still holds; far fewer half-planes for the scan match and clips).
    ``columns`` (each point's full-scan column, -1 off-grid) lets the hull skip the points
    that lie between others on their beam's ray (radial_extremes). ``front_m`` (each point's
    front_bound.front_range_bound) adds the vertical beam gap's candidates
    (front_bound.front_candidates), without which Lemma 1 needs two rings on the obstacle.
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if p.shape[0] == 0:
        return Area(EMPTY, np.zeros((0, 2)), np.zeros(0), source_vehicle, tag, index, 0.0)
    cand, z = _hull_input(p, sensor_xyz, sensor, k_sigma, with_pose, columns)
    front = np.zeros((0, 2)) if front_m is None else front_candidates(p, front_m, sensor_xyz, z, columns)
    z += extra_inflation_m

    def outline(c: np.ndarray) -> np.ndarray:
        return inflate(simplify_outer(convex_hull(c), SIMPLIFY_M, max_vertices=12, max_rounds=6), max(z, 1e-3))

    poly = outline(np.concatenate([cand, front]) if front.shape[0] else cand)
    a, b = halfplanes(poly)
    seen = halfplanes(outline(cand)) if front.shape[0] else (None, None)
    return Area(poly, a, b, source_vehicle, tag, index, float(z), *seen)


def _hull_input(p: np.ndarray, sensor_xyz: np.ndarray, sensor: SensorModel, k_sigma: float, with_pose: bool,
                columns: np.ndarray | None) -> tuple[np.ndarray, float]:
    """(the points of P(O) cup O^p that may be hull vertices, zeta_h) of non-empty points ``p`` (n, 3)."""
    s = np.asarray(sensor_xyz, dtype=np.float64)
    cols = None if columns is None else np.asarray(columns)
    if cols is not None and int((cols >= 0).sum()) >= 16 and cols.max() < sensor.columns:
        cand, d = _hull_candidates_by_column(p, s, sensor.max_range_m, cols.astype(np.intp, copy=False),
                                             sensor.columns)
        ext = float(np.hypot(*(p[:, :2].max(axis=0) - p[:, :2].min(axis=0))))
        far = float(d.max()) + ext
        z = sensor.noise_bound_m + zeta_r(far, sensor)
        if with_pose:
            z += zeta_pose(far, sensor, k_sigma)
        return cand, z
    pv = vertical_projection(p)
    po = oblique_projection(p, s, sensor.max_range_m)
    cand = np.concatenate([pv, po]) if cols is None else radial_extremes(pv, po, s, cols)
    return cand, zeta_h(p, s, sensor, k_sigma, with_pose)


def occupied_areas(groups: list[tuple], sensor_xyz: np.ndarray,
                   sensor: SensorModel, source_vehicle: str, k_sigma: float) -> list[Area]:
    """occupied_area for several obstacles of one sensor at once: ``groups`` of (points,
    full-scan columns, tag, index[, front_m]). The same areas as one call each (``front_m``,
    if given and not None, is occupied_area's).

    Groups with at least 16 on-grid points get their hull candidates (radial_extremes) and
    zeta_h in one vectorised pass over all of them, keyed by (group, column); the rest, and
    the hull, simplification and inflation of every group, go through occupied_area's steps.
    """
    return occupied_areas_many([(groups, sensor_xyz, sensor, source_vehicle)], k_sigma)[0]


def occupied_areas_many(batches: list[tuple[list, np.ndarray, SensorModel, str]], k_sigma: float
                        ) -> list[list[Area]]:
    """[occupied_areas(groups, sensor_xyz, sensor, source_vehicle, k_sigma) for each batch]:
    the obstacles of several sensors (e.g. every neighbour j's U_j of a frame). The hull
    candidates and zeta_h are per sensor; the hull, outer simplification, inflation by zeta_h
    and half-planes of all groups of all sensors then run as one batch (the same areas)."""
    outs, hull_in = [], {}
    for bi, (groups, sensor_xyz, sensor, source_vehicle) in enumerate(batches):
        out, hin = _hull_inputs_many(groups, sensor_xyz, sensor, source_vehicle, k_sigma)
        outs.append(out)
        hull_in.update({(bi, g): v for g, v in hin.items()})
    _finish_areas([b[0] for b in batches], outs, hull_in, [b[3] for b in batches])
    return outs


def _hull_inputs_many(groups: list[tuple], sensor_xyz: np.ndarray,
                      sensor: SensorModel, source_vehicle: str, k_sigma: float
                      ) -> tuple[list[Area | None], dict[int, tuple[np.ndarray, float, np.ndarray | None]]]:
    """occupied_areas up to the hull: (the areas of empty groups, {group: (hull candidates, zeta_h,
    the candidates without the vertical gap's or None)}): the groups that carry ``front_m``
    get the vertical gap's candidates (front_bound) too."""
    out, plain = _hull_inputs_plain(groups, sensor_xyz, sensor, source_vehicle, k_sigma)
    hull_in: dict[int, tuple[np.ndarray, float, np.ndarray | None]] = {}
    for g, (cand, z) in plain.items():
        bound = groups[g][4] if len(groups[g]) > 4 else None
        front = np.zeros((0, 2)) if bound is None else front_candidates(groups[g][0], bound, sensor_xyz, z,
                                                                         groups[g][1])
        hull_in[g] = (np.concatenate([cand, front]), z, cand) if front.shape[0] else (cand, z, None)
    return out, hull_in


def _hull_inputs_plain(groups: list[tuple], sensor_xyz: np.ndarray,
                       sensor: SensorModel, source_vehicle: str, k_sigma: float
                       ) -> tuple[list[Area | None], dict[int, tuple[np.ndarray, float]]]:
    """_hull_inputs_many without the vertical gap's candidates."""
    s = np.asarray(sensor_xyz, dtype=np.float64)
    out: list[Area | None] = [None] * len(groups)
    hull_in: dict[int, tuple[np.ndarray, float]] = {}
    fast, small = [], []
    for g, (pts, cols, tag, index, *_) in enumerate(groups):
        cols = np.asarray(cols)
        n_on = int((cols >= 0).sum())
        if pts.shape[0] and n_on >= 16 and cols.max() < sensor.columns:
            fast.append(g)
        elif pts.shape[0] == 0:
            out[g] = occupied_area(pts, s, sensor, source_vehicle, tag, index, k_sigma, columns=cols)
        elif n_on < 16:
            small.append(g)
        else:
            hull_in[g] = _hull_input(np.asarray(pts, dtype=np.float64).reshape(-1, 3), s, sensor, k_sigma, True,
                                     cols)
    if small:
        hull_in.update(_small_hull_inputs([np.asarray(groups[g][0], dtype=np.float64).reshape(-1, 3) for g in small],
                                          small, s, sensor, k_sigma))
    if not fast:
        return out, hull_in
    p = np.concatenate([np.asarray(groups[g][0], dtype=np.float64).reshape(-1, 3) for g in fast])
    cols = np.concatenate([np.asarray(groups[g][1]) for g in fast]).astype(np.intp, copy=False)
    sizes = np.array([groups[g][0].shape[0] for g in fast])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    gid = np.repeat(np.arange(len(fast)), sizes)
    n_col = sensor.columns
    dx, dy, d, reach = _radial_reach(p, s, sensor.max_range_m)
    on = cols >= 0
    idx = np.nonzero(on)[0]
    key = gid[idx] * n_col + cols[idx]
    dmin = np.full(len(fast) * n_col, np.inf)
    np.minimum.at(dmin, key, d[idx])
    rmax = np.full(len(fast) * n_col, -np.inf)
    np.maximum.at(rmax, key, reach[idx])
    near = idx[d[idx] == dmin[key]]
    near = near[np.unique(gid[near] * n_col + cols[near], return_index=True)[1]]
    far = idx[reach[idx] >= rmax[key] * (1.0 - 1e-9) - 1e-12]

    po = _project(s, dx, dy, d, reach, far)
    rr = np.hypot(po[:, 0] - s[0], po[:, 1] - s[1])
    kf = gid[far] * n_col + cols[far]
    order = np.lexsort((-rr, kf))
    ks = kf[order]
    first = order[np.concatenate([[True], ks[1:] != ks[:-1]])]
    far_g, far_po = gid[far[first]], po[first]
    near_g = gid[near]
    off = np.nonzero(~on)[0]
    off_g = gid[off]
    off_po = _project(s, dx, dy, d, reach, off) if off.size else np.zeros((0, 2))
    # per group zeta_h: farthest distance plus the extent of its points
    d_max = np.maximum.reduceat(d, starts)
    x_ext = np.maximum.reduceat(p[:, 0], starts) - np.minimum.reduceat(p[:, 0], starts)
    y_ext = np.maximum.reduceat(p[:, 1], starts) - np.minimum.reduceat(p[:, 1], starts)
    nb_ = np.searchsorted(near_g, np.arange(len(fast) + 1))
    fb_ = np.searchsorted(far_g, np.arange(len(fast) + 1))
    ob_ = np.searchsorted(off_g, np.arange(len(fast) + 1))
    for j, g in enumerate(fast):
        parts = [p[near[nb_[j]:nb_[j + 1]], :2], far_po[fb_[j]:fb_[j + 1]]]
        if ob_[j + 1] > ob_[j]:
            parts += [p[off[ob_[j]:ob_[j + 1]], :2], off_po[ob_[j]:ob_[j + 1]]]
        far_m = float(d_max[j]) + float(np.hypot(x_ext[j], y_ext[j]))
        z = sensor.noise_bound_m + zeta_r(far_m, sensor) + zeta_pose(far_m, sensor, k_sigma)
        hull_in[g] = (np.concatenate(parts), z)
    return out, hull_in


def _small_hull_inputs(ps: list[np.ndarray], keys: list[int], s: np.ndarray, sensor: SensorModel, k_sigma: float
                       ) -> dict[int, tuple[np.ndarray, float]]:
    """_hull_input of groups with fewer than 16 on-grid points (all of P(O) cup O^p is kept,
    as radial_extremes does then), all at once: the projections are elementwise and zeta_h
    comes from per-group maxima and minima (the same values)."""
    p = np.concatenate(ps)
    sizes = np.array([q.shape[0] for q in ps])
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    pv = vertical_projection(p)
    po = oblique_projection(p, s, sensor.max_range_m)
    d = np.hypot(p[:, 0] - s[0], p[:, 1] - s[1])
    d_max = np.maximum.reduceat(d, starts).tolist()
    lo = np.minimum.reduceat(p[:, :2], starts, axis=0)
    hi = np.maximum.reduceat(p[:, :2], starts, axis=0)
    ext = np.hypot(*(hi - lo).T).tolist()
    out = {}
    for g, s0, n, dm, e in zip(keys, starts.tolist(), sizes.tolist(), d_max, ext):
        far = dm + e
        z = sensor.noise_bound_m + zeta_r(far, sensor)
        z += zeta_pose(far, sensor, k_sigma)
        out[g] = (np.concatenate([pv[s0:s0 + n], po[s0:s0 + n]]), z)
    return out


def _finish_areas(groups: list[list], out: list[list], hull_in: dict[tuple[int, int], tuple],
                  source_vehicle: list[str]) -> None:
    """occupied_area's last steps (hull, outer simplification, inflation by zeta_h, half-planes)
    for the groups in ``hull_in`` ((batch, group) -> (hull candidates, zeta_h, the candidates
    without the vertical gap's or None: if given, Area.seen_planes is that area's)), written into
    ``out[batch][group]``; the batched steps give the same polygons as one call each."""
    gs = sorted(hull_in)
    if not gs:
        return
    # the areas, then (for the groups that reach across the vertical gap) the areas without
    # that reach, all in one batch
    wide = [g for g in gs if hull_in[g][2] is not None]
    hulls = simplify_outer_many(convex_hull_many([hull_in[g][0] for g in gs] + [hull_in[g][2] for g in wide]),
                                SIMPLIFY_M, max_vertices=12, max_rounds=6)
    zs = [hull_in[g][1] for g in gs]
    zs_all = zs + [hull_in[g][1] for g in wide]
    polys = inflate_many(hulls, [max(z, 1e-3) for z in zs_all])
    planes = halfplanes_many(polys)
    seen = dict(zip(wide, planes[len(gs):]))
    for (bi, g), z, poly, (a, b) in zip(gs, zs, polys[:len(gs)], planes[:len(gs)]):
        tag, index = groups[bi][g][2], groups[bi][g][3]
        out[bi][g] = Area(poly, a, b, source_vehicle[bi], tag, index, float(z), *seen.get((bi, g), (None, None)))


def body_area(footprint_m: np.ndarray, source_vehicle: str, index: int, margin_m: float) -> Area:
    """Occupied area of a reported vehicle body: its footprint inflated by the pose margin."""
    poly = inflate(convex_hull(footprint_m), max(margin_m, 1e-3))
    a, b = halfplanes(poly)
    return Area(poly, a, b, source_vehicle, "body", index, float(margin_m))


def body_shadow_area(footprint_m: np.ndarray, height_m: float, sensor_xyz: np.ndarray, max_range_m: float,
                     source_vehicle: str, index: int, margin_m: float, sensor_margin_m: float = 0.0) -> Area:
    """What a reported vehicle body hides from a sensor within its range: the body box
    (footprint F inflated by the pose margin, up to ``height_m`` = H) with its shadow.

    A ground point s + mu (f - s), f in F, is hidden by the prism iff mu <= k = h / (h - H)
    (its ray passes over f at height h (1 - 1/mu) <= H); the union over mu in [1, lam] of
    these homothets of F about s is conv(F cup s + lam (F - s)) (the projection of a
    perspective cone). Within range R only mu <= R / dist(s, F) matters, so one uniform
    lam = min(k, R / dist(s, F)) (k = inf for a top at or above the sensor) gives a hull that
    holds the whole shadow up to R (a roof between two rings still casts its whole shadow),
    which is then clipped to the polygon circumscribing the range disc.

    ``sensor_margin_m``: the bound delta on the sensor's own position (k sigma_pos). With
    lam taken for the nearest sensor position (dist - delta) and R + delta, s + lam (f - s)
    is affine in s, so the shadows of every sensor position in the disc lie in the hull of
    those cast from the vertices of the octagon around it."""
    fp = inflate(convex_hull(np.asarray(footprint_m, np.float64)), max(margin_m, 1e-3))
    s0 = np.asarray(sensor_xyz, np.float64)
    delta = max(float(sensor_margin_m), 0.0)
    reach_m = float(max_range_m) + delta
    d = point_distance(s0[:2], fp) - delta
    lam = reach_m / d if d > 1e-3 else reach_m / 1e-3
    drop = float(s0[2]) - float(height_m)
    if drop > 1e-9:
        lam = min(lam, float(s0[2]) / drop)
    lam = max(lam, 1.0)
    if delta > 0:
        sensors = regular_polygon(s0[:2], delta, 8, outer=True)
    else:
        sensors = s0[None, :2]
    proj = [sc[None, :] + lam * (fp - sc[None, :]) for sc in sensors]
    poly = convex_hull(np.vstack([fp, *proj]))
    disc = regular_polygon(s0[:2], reach_m, 32, outer=True)
    cut = clip_convex(poly, disc)
    poly = cut if cut.shape[0] >= 3 else poly
    a, b = halfplanes(poly)
    return Area(poly, a, b, source_vehicle, "body", index, float(margin_m))


#: body_shadow_area's smallest footprint inflation [m] (wall_shadow takes it back).
_WALL_INFLATION_M = 1e-3


def wall_shadow(footprint_m: np.ndarray, height_m: float, sensor_xyz: np.ndarray, max_range_m: float,
                sensor_margin_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What a default-map wall hides from the sensor, for every sensor position within
    ``sensor_margin_m``: (polygon, a_l, b_l) of body_shadow_area of the wall's prism with its
    half-planes moved inward by the largest shift of its boundary.

    body_shadow_area's nominal region is s + mu (f - s) with mu <= k (hidden, for the
    nominal sensor); the same f and mu from a sensor displaced by delta moves the point by at
    most (mu - 1) delta <= delta R / d (d the wall's distance, R the region's reach), and the
    footprint's 1 mm inflation (an octagon: up to 1 mm / cos(pi / 8)) moves it the same way.
    Shrunk by (delta + that) (1 + R / d), the region is hidden from every such sensor."""
    area = body_shadow_area(footprint_m, height_m, sensor_xyz, max_range_m, "map", -1, _WALL_INFLATION_M)
    s = np.asarray(sensor_xyz, np.float64)[:2]
    d = point_distance(s, np.asarray(footprint_m, np.float64))
    reach = float(np.max(np.hypot(*(area.polygon_m - s).T)))
    slack = _WALL_INFLATION_M / math.cos(math.pi / 8.0)
    m = (sensor_margin_m + slack) * (1.0 + reach / max(d, 1e-3)) + 1e-6
    return area.polygon_m, area.a_l, area.b_l + m


def _project(s, dx: np.ndarray, dy: np.ndarray, d: np.ndarray, reach: np.ndarray, k: np.ndarray) -> np.ndarray:
    """World xy of points k pushed out from the sensor s to their radial reach (the
    oblique projection O^p or the vertical projection, whichever ``reach`` holds); a point
    under the sensor (d ~ 0) stays where it is."""
    dk = d[k]
    ok = dk > 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = np.where(ok, dx[k] / dk, 0.0)
        uy = np.where(ok, dy[k] / dk, 0.0)
    r = np.where(ok, reach[k], 0.0)
    out = np.empty((k.size, 2))
    out[:, 0] = s[0] + ux * r + np.where(ok, 0.0, dx[k])
    out[:, 1] = s[1] + uy * r + np.where(ok, 0.0, dy[k])
    return out


def _radial_reach(p: np.ndarray, s, max_range_m: float):
    """Offsets (dx, dy) and horizontal distance d of points p from the sensor s, and how far
    from the sensor each point's ray meets the ground (its oblique projection O^p), capped
    at max range for points at or above the sensor height (no ground hit)."""
    dx = p[:, 0] - s[0]
    dy = p[:, 1] - s[1]
    d = np.hypot(dx, dy)
    h = s[2]
    drop = h - p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(drop > 1e-9, h / drop, np.inf)
    reach = np.minimum(d * scale, np.maximum(max_range_m, d))
    return dx, dy, d, reach
