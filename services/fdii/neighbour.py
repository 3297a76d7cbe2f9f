"""A neighbour's data in the victim's frame: O(x_j, S_j), O^b_k(x_A, S_j), U_jk, U^u_j, free space."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from proto.scan import BodySize, Pose, SensorModel
from proto.sim import SimMap
from services.perception.bodies import KnownBody, body_point_mask
from services.perception.cluster import grid_components, split_labels
from services.perception.config import PerceptionConfig
from services.perception.front_bound import front_range_bound
from services.perception.geometry import halfplanes, hbar
from services.perception.observation import observe_above
from services.perception.occupied_area import Area, occupied_areas_many, zeta_pose
from services.perception.pipeline import Perception, body_tolerance_m
from services.perception.prune import map_mask_bounded
from services.fdii.visibility import FreeSpace, angular_columns, beam_range_image, free_space


@dataclass(frozen=True, eq=False)
class NeighbourView:
    """One vehicle's frame as the victim holds it (decoded scan, world pose via ``pose``).

    ``ranges_m`` (channels x column_count) starts at full-scan column ``column_start``;
    ``extra_points_m`` are off-grid returns in the sensor frame. For the victim a ready
    ``perception`` may be given.
    """

    vehicle_id: str
    ranges_m: np.ndarray
    sensor: SensorModel
    pose: Pose
    body_pose: Pose | None = None
    body: BodySize | None = None
    extra_points_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    column_start: int = 0
    perception: Perception | None = None
    map_pose_stddev: tuple[float, float] | None = None
    """(position, yaw) 1-sigma of this view's frame against the default map (world frame):
    None = the sensor's stated ones. A view registered to the victim's frame
    (registration.register_view) carries sigmas relative to the victim in ``sensor`` and the
    victim's bound plus the registration's here."""

    def known_body(self) -> KnownBody | None:
        """This vehicle's reported body (explains its car in the others' scans)."""
        if self.body_pose is None or self.body is None:
            return None
        return KnownBody(self.vehicle_id, self.body_pose, self.body, self.sensor.pose_position_stddev_m,
                         self.sensor.pose_yaw_stddev_rad)


@dataclass(frozen=True, eq=False)
class NeighbourData:
    """What the scan match needs of neighbour j: its areas U_j (per victim box, residual, bodies)."""

    vehicle_id: str
    sensor: SensorModel
    sensor_xyz: np.ndarray
    box_areas: dict[int, Area]
    residual_areas: list[Area]
    body_areas: list[Area]
    free: FreeSpace
    n_points: int
    obstacle_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """j's own obstacle returns (xy, after map pruning and ground removal, bodies excluded)."""
    beam_range_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    """j's full-scan range image, -inf where it gives no evidence (visibility.beam_range_image)."""

    @cached_property
    def areas(self) -> list[Area]:
        """U_j: every non-empty occupied area of j (boxes, residual clusters, bodies)."""
        return [a for a in (*self.box_areas.values(), *self.residual_areas, *self.body_areas) if not a.empty]

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi): the axis-aligned bounding boxes of ``areas``, (n, 2) each."""
        return area_bounds(self.areas)


def area_bounds(areas: list[Area]) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (n, 2) bounding boxes of the areas' polygons (empty areas: an inverted box).

    One pass over all vertices (segment-wise min / max: the same values as per polygon)."""
    lo = np.full((len(areas), 2), np.inf)
    hi = np.full((len(areas), 2), -np.inf)
    idx = [i for i, a in enumerate(areas) if not a.empty]
    if idx:
        polys = [areas[i].polygon_m for i in idx]
        starts = np.concatenate(([0], np.cumsum([p.shape[0] for p in polys])[:-1]))
        v = np.concatenate(polys)
        lo[idx] = np.minimum.reduceat(v, starts, axis=0)
        hi[idx] = np.maximum.reduceat(v, starts, axis=0)
    return lo, hi


def prepare_neighbour(nb: NeighbourView, victim: Perception, roi_polygons: list[np.ndarray],
                      static_map: SimMap | None, known_bodies: list[KnownBody], config: PerceptionConfig) -> NeighbourData:
    """O(x_j, S_j) cropped to the columns that look at the victim's areas, then U_jk and U^u_j.

    j's obstacle points are clustered; a cluster touching the victim's box B_k (within the
    pose/noise bounds and one grid cell) is O^b_k(x_A, S_j) and makes U_jk; the other
    clusters make U^u_j; points on reported bodies (the victim's own included) make body
    areas (they still shadow). All from j's sensor position, inflated by j's zeta_h + pose term.
    """
    return prepare_neighbours([nb], victim, roi_polygons, static_map, known_bodies, config)[0]


def prepare_neighbours(nbs: list[NeighbourView], victim: Perception, roi_polygons: list[np.ndarray],
                       static_map: SimMap | None, known_bodies: list[KnownBody], config: PerceptionConfig
                       ) -> list[NeighbourData]:
    """[prepare_neighbour(nb, ...) for nb in nbs]: each neighbour's groups (bodies, O^b_k,
    residual clusters) as prepare_neighbour finds them, then the occupied areas U_j of all
    neighbours in one batch (occupied_areas_many: the same areas as one batch each)."""
    planes = [halfplanes(b.footprint_m) for b in victim.boxes]  # the victim's B_k, the same for every j
    parts = [_neighbour_groups(nb, victim, roi_polygons, static_map, known_bodies, config, planes) for nb in nbs]
    areas = occupied_areas_many([(p.groups, p.sensor_xyz, nb.sensor, nb.vehicle_id) for nb, p in zip(nbs, parts)],
                                config.k_sigma)
    out = []
    for nb, p, ar in zip(nbs, parts, areas):
        box_areas = {g[3]: a for g, a in zip(p.groups[p.n_body:p.n_box], ar[p.n_body:p.n_box])}
        r = p.ranges_m
        out.append(NeighbourData(nb.vehicle_id, nb.sensor, p.sensor_xyz, box_areas, ar[p.n_box:], ar[:p.n_body],
                                 p.free, p.n_points, np.ascontiguousarray(p.rest_xy, dtype=np.float64),
                                 beam_range_image(r, nb.sensor, nb.column_start) if r.ndim == 2
                                 else np.zeros((0, 0), np.float32)))
    return out


@dataclass(frozen=True, eq=False)
class _Groups:
    """prepare_neighbour before the occupied areas: j's point groups (bodies first, then the
    O^b_k, then the residual clusters) and what NeighbourData keeps besides U_j."""

    sensor_xyz: np.ndarray
    ranges_m: np.ndarray
    free: FreeSpace
    groups: list[tuple[np.ndarray, np.ndarray, str, int, np.ndarray]]
    """(points, full-scan columns, tag, index, front_bound.front_range_bound per point)."""
    n_body: int
    n_box: int
    n_points: int
    rest_xy: np.ndarray


def _neighbour_groups(nb: NeighbourView, victim: Perception, roi_polygons: list[np.ndarray],
                      static_map: SimMap | None, known_bodies: list[KnownBody], config: PerceptionConfig,
                      box_planes: list | None = None) -> _Groups:
    """prepare_neighbour's groups of j's points (see there); ``box_planes``: match_clusters'."""
    s = nb.sensor
    pose = nb.pose
    sensor_xyz = np.array([pose.x_m, pose.y_m, pose.z_m])
    r = np.asarray(nb.ranges_m, dtype=np.float32)
    # j's columns toward the box around the victim's areas (what the victim asked j about),
    # not only toward the areas: an obstacle j sees there beside a victim area is j's report
    polys = [q for q in roi_polygons if q.shape[0]]
    if polys:
        allp = np.concatenate(polys)
        (x0, y0), (x1, y1) = allp.min(axis=0), allp.max(axis=0)
        polys = [np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])]
    cols_full = angular_columns(s, sensor_xyz, pose.yaw_rad, polys)
    win_cols = (nb.column_start + np.arange(r.shape[1] if r.ndim == 2 else 0)) % s.columns
    win_mask = cols_full[win_cols] if r.ndim == 2 else np.zeros(0, bool)
    obs = observe_above(r, nb.extra_points_m, s, pose, config.zeta_z_m, nb.column_start, win_mask)
    fs = free_space(r, s, sensor_xyz, pose.yaw_rad, config.zeta_z_m, config.min_obstacle_height_m,
                    nb.column_start, win_mask)
    s_map = s if nb.map_pose_stddev is None else \
        replace(s, pose_position_stddev_m=nb.map_pose_stddev[0], pose_yaw_stddev_rad=nb.map_pose_stddev[1])
    on_map = map_mask_bounded(obs.points_m, static_map, sensor_xyz, s_map, config.map_margin_m, config.k_sigma)
    pts, col = obs.points_m[~on_map], obs.column[~on_map]
    front = front_range_bound(r, s, nb.column_start, obs.channel[~on_map], col, float(sensor_xyz[2]), config.zeta_z_m)
    free = np.ones(pts.shape[0], dtype=bool)
    groups: list[tuple[np.ndarray, np.ndarray, str, int, np.ndarray]] = []
    for i, kb in enumerate(known_bodies):
        if kb.vehicle_id == nb.vehicle_id:
            continue
        if not free.any():
            break
        m = np.nonzero(body_point_mask(pts, kb, body_tolerance_m(pts, kb, s, sensor_xyz, config), free))[0]
        if m.size:
            free[m] = False
            groups.append((pts[m], col[m], "body", i, front[m]))
    n_body = len(groups)
    rest, rest_col, rest_front = pts[free], col[free], front[free]
    labels, k = grid_components(rest[:, :2], config.cluster_cell_m) if rest.shape[0] else (np.zeros(0, int), 0)
    clusters = split_labels(labels, k)
    owner = match_clusters(rest[:, :2], clusters, victim, s, sensor_xyz, config, box_planes)
    claimed = np.zeros(len(clusters), dtype=bool)
    for cis in owner.values():
        claimed[cis] = True
    for bi, cis in owner.items():
        ix = np.concatenate([clusters[c] for c in cis])
        groups.append((rest[ix], rest_col[ix], "obstacle", bi, rest_front[ix]))
    n_box = len(groups)
    groups += [(rest[c], rest_col[c], "residual", ci, rest_front[c]) for ci, c in enumerate(clusters)
               if not claimed[ci]]
    return _Groups(sensor_xyz, r, fs, groups, n_body, n_box, int(pts.shape[0]), rest[:, :2])


def match_clusters(xy: np.ndarray, clusters: list[np.ndarray], victim: Perception, sensor: SensorModel,
                   sensor_xyz: np.ndarray, config: PerceptionConfig, box_planes: list | None = None
                   ) -> dict[int, list[int]]:
    """O^b_k(x_A, S_j): j's clusters touching the victim's box B_k (within the pose/noise bounds
    and one grid cell), as {box index: cluster indices}. Bounding boxes are compared for all
    pairs at once; only overlapping pairs are tested point by point. ``box_planes``: the
    half-planes of every B_k (halfplanes(box.footprint_m)) if already built."""
    owner: dict[int, list[int]] = {}
    if not clusters or not victim.boxes:
        return owner
    lab = np.concatenate(clusters)
    starts = np.concatenate([[0], np.cumsum([c.size for c in clusters])[:-1]])
    q = xy[lab]
    c_lo = np.minimum.reduceat(q, starts, axis=0)
    c_hi = np.maximum.reduceat(q, starts, axis=0)
    boxes = victim.boxes
    tols = []
    for box in boxes:
        d = float(np.hypot(*(box.center_m[:2] - sensor_xyz[:2])))
        tols.append(config.cluster_cell_m + sensor.noise_bound_m + victim.sensor.noise_bound_m
                    + zeta_pose(d, sensor, config.k_sigma) + zeta_pose(d, victim.sensor, config.k_sigma))
    # every B_k's bounding box in one pass (segment-wise min / max: the same values as per box)
    fps = [box.footprint_m for box in boxes]
    f_starts = np.concatenate(([0], np.cumsum([f.shape[0] for f in fps])[:-1]))
    f_all = np.concatenate(fps)
    tol_b = np.array(tols, dtype=f_all.dtype)[:, None]
    lo = np.minimum.reduceat(f_all, f_starts, axis=0) - tol_b
    hi = np.maximum.reduceat(f_all, f_starts, axis=0) + tol_b
    near_all = ((c_hi[None, :, 0] >= lo[:, None, 0]) & (c_lo[None, :, 0] <= hi[:, None, 0])
                & (c_hi[None, :, 1] >= lo[:, None, 1]) & (c_lo[None, :, 1] <= hi[:, None, 1]))
    xy_abs = max(float(np.abs(c_lo).max()), float(np.abs(c_hi).max()))  # max |x|, |y| of all points (NaN: NaN)
    for bi in np.flatnonzero(near_all.any(axis=1)).tolist():
        # points_in_convex's half-planes, once per box
        a, b = halfplanes(boxes[bi].footprint_m) if box_planes is None else box_planes[bi]
        for ci in _touching(xy, clusters, np.flatnonzero(near_all[bi]), a, b, tols[bi], xy_abs):
            owner.setdefault(bi, []).append(ci)
    return owner


def _touching(xy: np.ndarray, clusters: list[np.ndarray], near: np.ndarray, a: np.ndarray, b: np.ndarray,
              tol: float, xy_abs: float | None = None) -> list[int]:
    """[ci for ci in near if (hbar(xy[clusters[ci]], a, b) <= tol).any()], with hbar of all
    the near clusters' points in one call: its values may differ from the per-cluster call
    only by rounding (a few ulp of |x| + |y| + |b|), so a cluster whose batched minimum is
    more than ``eps`` (a million times that) below / above ``tol`` is decided as the
    per-cluster test decides it; only the others (and NaN) are tested cluster by cluster.
    ``xy_abs``: max |x|, |y| over ``xy`` if known (NaN if any is NaN)."""
    near_l = near.tolist()
    if a.shape[0] == 0:
        return [int(ci) for ci in near_l if (hbar(xy[clusters[ci]], a, b) <= tol).any()]
    if xy_abs is None:
        xy_abs = float(np.abs(xy).max())
    eps = 1e-9 * (2.0 * xy_abs + float(np.abs(b).max()) + 1.0)
    # every _SAMPLE-th point first: a cluster with a sampled point surely inside touches B_k
    sure = set()
    big = [ci for ci in near_l if clusters[ci].size > 4 * _SAMPLE]
    if big:
        parts = [clusters[ci][::_SAMPLE] for ci in big]
        seg = np.concatenate(([0], np.cumsum([p.size for p in parts])[:-1]))
        h_min = np.minimum.reduceat(hbar(xy[np.concatenate(parts)], a, b), seg).tolist()
        sure = {ci for ci, h in zip(big, h_min) if h <= tol - eps}
    rest = [ci for ci in near_l if ci not in sure]
    h_rest = {}
    if len(rest) > 1:
        seg = np.concatenate(([0], np.cumsum([clusters[ci].size for ci in rest])[:-1]))
        h_min = np.minimum.reduceat(hbar(xy[np.concatenate([clusters[ci] for ci in rest])], a, b), seg).tolist()
        h_rest = dict(zip(rest, h_min))
    out = []
    for ci in near_l:
        h = h_rest.get(ci, np.nan)
        if ci in sure or h <= tol - eps or (not h > tol + eps and (hbar(xy[clusters[ci]], a, b) <= tol).any()):
            out.append(int(ci))
    return out


#: _touching samples every this many points of a large cluster before testing all of them.
_SAMPLE = 8
