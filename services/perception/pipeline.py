"""perceive(): O(x, S) -> prune map -> ground removal -> explain bodies -> detect -> O^b_k, O^u."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from proto.scan import BodySize, Pose, SensorModel
from proto.sim import SimMap
from services.perception.bodies import KnownBody, as_known_bodies, body_point_mask
from services.perception.config import PerceptionConfig
from services.perception.detector import Box, Detector, detect_with_fits, fit_box, geometric_detector
from services.perception.front_bound import front_of, front_range_bound
from services.perception.geometry import hbar
from services.perception.observation import Observation, observe, observe_above
from services.perception.occupied_area import occupied_area, occupied_areas, zeta_pose, zeta_r
from services.perception.prune import ground_mask, map_mask_bounded


@dataclass(frozen=True, eq=False)
class Perception:
    """One vehicle's perception of one frame.

    ``points_m`` are the obstacle points of O(x, S) (after map pruning and ground removal),
    with their beams (``channel``/``column``, -1 off-grid); ``boxes`` the detected O^b_k;
    ``bodies`` the points explained by reported vehicle bodies (Box with source "body");
    ``residual_clusters`` the clusters of O^u (index arrays into ``points_m``).
    """

    observation: Observation
    sensor: SensorModel
    pose: Pose
    points_m: np.ndarray
    channel: np.ndarray
    column: np.ndarray
    boxes: list[Box]
    bodies: list[Box]
    residual_clusters: list[np.ndarray]
    clutter_idx: np.ndarray
    ground_count: int = 0
    map_count: int = 0
    known_bodies: tuple[KnownBody, ...] = field(default_factory=tuple)
    box_areas_m: dict = field(default_factory=dict, repr=False)
    """U_Ak already built from box k's final points (by absorb_fragments), by (box index, k_sigma)."""
    front_m: np.ndarray | None = field(default=None, repr=False)
    """Per point of ``points_m``, front_bound.front_range_bound: how near the sensor the
    obstacle holding it may begin, from the beams below it in its column (+inf: no bound).
    The occupied areas use it to hold an obstacle's front across the vertical beam gap (Lemma 1)."""

    @property
    def sensor_xyz(self) -> np.ndarray:
        return self.observation.sensor_xyz

    @property
    def residual_points_m(self) -> np.ndarray:
        """O^u(x, S): obstacle points in no box and on no reported body."""
        if not self.residual_clusters:
            return np.zeros((0, 3))
        return self.points_m[np.concatenate(self.residual_clusters)]

    def residual_cluster_points(self, i: int) -> np.ndarray:
        return self.points_m[self.residual_clusters[i]]


def body_tolerance_m(points_m: np.ndarray, body: KnownBody, sensor: SensorModel, sensor_xyz: np.ndarray,
                     config: PerceptionConfig) -> float:
    """Tolerance for explaining points by a body: margin + zeta_n + zeta_r + both pose bounds."""
    d = float(np.hypot(body.pose.x_m - sensor_xyz[0], body.pose.y_m - sensor_xyz[1])) \
        + 0.5 * float(np.hypot(body.size.length_m, body.size.width_m))
    return (config.body_margin_m + sensor.noise_bound_m + zeta_r(d, sensor) + zeta_pose(d, sensor, config.k_sigma)
            + body.pose_margin_m(config.k_sigma))


def absorb_fragments(pts: np.ndarray, box_idx: list[np.ndarray], res_idx: list[np.ndarray], sensor: SensorModel,
                     sensor_xyz: np.ndarray, config: PerceptionConfig, columns: np.ndarray | None = None,
                     built: dict | None = None, grown: set | None = None, front_m: np.ndarray | None = None
                     ) -> list[np.ndarray]:
    """Merge residual fragments lying in a box's own occupied area U_Ak into that box (in place).

    Far objects are sampled more sparsely than the grid cell, so a car's far roof edge can
    split off as a few stray points; they lie inside the area the box's points already
    occupy or shadow (U_Ak from this sensor), so they belong to that obstacle.
    Returns the residual clusters left. ``built``, if given, receives {k: U_Ak} for the boxes
    whose area was built here and that absorbed nothing (their final U_Ak); ``grown`` the
    indices of the boxes that absorbed a fragment. ``front_m``: per point, occupied_area's.
    """
    if not box_idx or not res_idx:
        return res_idx
    if columns is None:
        columns = np.full(pts.shape[0], -1, np.int32)
    grown = set() if grown is None else grown
    b_lo = [pts[bi, :2].min(axis=0) for bi in box_idx]
    b_hi = [pts[bi, :2].max(axis=0) for bi in box_idx]
    c_lo = [pts[c, :2].min(axis=0) for c in res_idx]
    c_hi = [pts[c, :2].max(axis=0) for c in res_idx]
    # U_Ak is only ever asked for while box k has absorbed nothing (its first test comes
    # before any absorption), i.e. of its original points and bounding box: every box that
    # some fragment's box test can reach gets its area in one batch (the same areas)
    reach = ~((np.array(b_lo)[:, None, :] > np.array(c_hi)[None, :, :] + 3.0).any(axis=2)
              | (np.array(b_hi)[:, None, :] < np.array(c_lo)[None, :, :] - 3.0).any(axis=2))
    need = np.nonzero(reach.any(axis=1))[0].tolist()
    areas: dict[int, object] = dict(zip(need, occupied_areas(
        [(pts[box_idx[k]], columns[box_idx[k]], "obstacle", k, front_of(front_m, box_idx[k])) for k in need],
        sensor_xyz, sensor, "self", config.k_sigma)))
    left: list[np.ndarray] = []
    for c, lo, hi in zip(res_idx, c_lo, c_hi):
        q = pts[c]
        for k, bi in enumerate(box_idx):
            if (b_lo[k] > hi + 3.0).any() or (b_hi[k] < lo - 3.0).any():
                continue
            if k not in areas:
                areas[k] = occupied_area(pts[bi], sensor_xyz, sensor, "self", "obstacle", k,
                                         config.k_sigma, columns=columns[bi],
                                         front_m=front_of(front_m, bi))
            # points_in_convex(q, U_Ak, cell) with U_Ak's own half-planes (halfplanes_many: the same values)
            if (hbar(q[:, :2], areas[k].a_l, areas[k].b_l) <= config.cluster_cell_m).all():
                box_idx[k] = np.concatenate([box_idx[k], c])
                b_lo[k], b_hi[k] = np.minimum(b_lo[k], lo), np.maximum(b_hi[k], hi)
                grown.add(k)
                break
        else:
            left.append(c)
    if built is not None:
        built.update({k: a for k, a in areas.items() if k not in grown})
    return left


@dataclass(frozen=True, eq=False)
class PrunedScan:
    """The first steps of perceive, which depend on the scan, the pose and the map only (not
    on the reported bodies): O(x, S) above the ground (``above``, observe_above) and which of
    its points the default map explains (``on_map``, map_mask_bounded with the perception's
    margin and the sensor's pose bound)."""

    above: Observation
    on_map: np.ndarray


def prune_scan(ranges_m: np.ndarray, extra_points_m: np.ndarray | None, sensor: SensorModel, pose: Pose,
               static_map: SimMap | None, config: PerceptionConfig, column_start: int = 0) -> PrunedScan:
    """PrunedScan of one scan: O(x, S) above the ground only (observe_above: the same points,
    in the same order, as observe + ground_mask) and its default-map mask."""
    up = observe_above(ranges_m, extra_points_m, sensor, pose, config.zeta_z_m, column_start)
    return PrunedScan(up, map_mask_bounded(up.points_m, static_map, up.sensor_xyz, sensor, config.map_margin_m,
                                           config.k_sigma))


def perceive(ranges_m: np.ndarray, extra_points_m: np.ndarray | None, sensor: SensorModel, pose: Pose,
             static_map: SimMap | None, config: PerceptionConfig, body_pose: Pose | None = None,
             body: BodySize | None = None, known_bodies=(), column_start: int = 0,  # noqa: ANN001
             detector: Detector | None = None, pruned: PrunedScan | None = None) -> Perception:
    """Perception of one scan: O(x, S) -> pruned O -> bodies explained -> boxes O^b_k and residual O^u.

    ``known_bodies``: vehicles that report themselves, as KnownBody or (vehicle_id,
    body_pose, BodySize[, sigma_pos_m, sigma_yaw_rad]); their points are explained (real),
    never boxes or residual. ``body_pose``/``body`` are the perceiving vehicle's own (its own
    returns, if any, are dropped). ``pruned``: prune_scan(ranges_m, extra_points_m, sensor,
    pose, static_map, config, column_start) if the caller already built it (for the frame's
    registration). Raises ValueError on bad input.
    """
    if not isinstance(config, PerceptionConfig):
        raise ValueError("perceive needs a PerceptionConfig")
    # the full observation is built only if someone asks for it
    if pruned is None:
        pruned = prune_scan(ranges_m, extra_points_m, sensor, pose, static_map, config, column_start)
    up, w = pruned.above, pruned.on_map
    obs = LazyObservation(up.ranges_m, extra_points_m, sensor, pose, column_start, up.sensor_xyz, up.yaw_rad)
    pts, ch, col = up.points_m, up.channel, up.column
    n_ground = _valid_returns(up.ranges_m, extra_points_m, sensor) - pts.shape[0]
    keep = np.nonzero(~w)[0]
    pts, ch, col = pts[keep], ch[keep], col[keep]
    front = front_range_bound(up.ranges_m, sensor, column_start, ch, col, float(up.sensor_xyz[2]), config.zeta_z_m)
    kbs = list(as_known_bodies(known_bodies))
    own_mask = np.zeros(pts.shape[0], dtype=bool)
    if body_pose is not None and body is not None:
        own = KnownBody("self", body_pose, body)
        own_mask = body_point_mask(pts, own, config.body_margin_m + sensor.noise_bound_m)
    free = ~own_mask
    bodies: list[Box] = []
    for kb in kbs:
        cand = np.nonzero(free)[0]
        if cand.size == 0:
            break
        tol = body_tolerance_m(pts, kb, sensor, obs.sensor_xyz, config)
        m = body_point_mask(pts[cand], kb, tol)
        if m.any():
            idx = cand[m]
            free[idx] = False
            bodies.append(fit_box(pts[idx], idx, "body", kb.vehicle_id))
    rest = np.nonzero(free)[0]
    fits: list[Box | None]
    if detector is None or detector is geometric_detector:
        box_cl, res_cl, fits = detect_with_fits(pts[rest], ch[rest], col[rest], sensor, obs.sensor_xyz, obs.yaw_rad,
                                                config)
    else:
        box_cl, res_cl = detector(pts[rest], ch[rest], col[rest], sensor, obs.sensor_xyz, obs.yaw_rad, config)
        fits = [None] * len(box_cl)
    box_idx = [rest[c] for c in box_cl]
    built: dict = {}
    grown: set = set()
    res_idx = absorb_fragments(pts, box_idx, [rest[c] for c in res_cl], sensor, obs.sensor_xyz, config, col,
                               built, grown, front)
    # B_k of a box that absorbed nothing is the detector's fit of the same points
    boxes = [replace(f, indices=i) if f is not None and k not in grown else fit_box(pts[i], i)
             for k, (i, f) in enumerate(zip(box_idx, fits))]
    res_cl = res_idx
    residual = [c for c in res_cl if c.size >= config.min_residual_points]
    small = [c for c in res_cl if c.size < config.min_residual_points]
    clutter = np.concatenate(small) if small else np.zeros(0, np.int64)
    return Perception(obs, sensor, pose, pts, ch, col, boxes, bodies, residual, clutter,
                      int(n_ground), int(w.sum()), tuple(kbs), {(k, config.k_sigma): a for k, a in built.items()},
                      front)


def _valid_returns(r: np.ndarray, extra_points_m: np.ndarray | None, sensor: SensorModel) -> int:
    """Number of points of O(x, S): returned beams within range plus the off-grid points."""
    n = int(np.count_nonzero(np.isfinite(r) & (r > 0) & (r <= sensor.max_range_m)))
    return n + (0 if extra_points_m is None else int(np.asarray(extra_points_m).reshape(-1, 3).shape[0]))


class LazyObservation(Observation):
    """O(x, S) as :func:`observe` gives it, converted from the scan only on first access.

    The pipeline itself needs only the points above the ground (observe_above); the full
    observation (ground included) stays available for anyone who reads it.
    """

    _FULL = ("points_m", "channel", "column")

    def __init__(self, ranges_m: np.ndarray, extra_points_m: np.ndarray | None, sensor: SensorModel, pose: Pose,
                 column_start: int, sensor_xyz: np.ndarray, yaw_rad: float) -> None:  # noqa: D107
        object.__setattr__(self, "_args", (extra_points_m, sensor, pose))
        object.__setattr__(self, "ranges_m", ranges_m)
        object.__setattr__(self, "column_start", int(column_start))
        object.__setattr__(self, "sensor_xyz", sensor_xyz)
        object.__setattr__(self, "yaw_rad", float(yaw_rad))

    def __getattr__(self, name: str):  # noqa: ANN204
        if name in LazyObservation._FULL:
            extra, sensor, pose = object.__getattribute__(self, "_args")
            full = observe(self.ranges_m, extra, sensor, pose, self.column_start)
            for f in LazyObservation._FULL:
                object.__setattr__(self, f, getattr(full, f))
            return getattr(full, name)
        raise AttributeError(name)
