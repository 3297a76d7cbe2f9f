"""perceive(): O(x, S) -> prune map -> ground removal -> explain bodies -> detect -> O^b_k, O^u."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from proto.scan import BodySize, Pose, SensorModel
from proto.sim import SimMap
from services.perception.bodies import KnownBody, as_known_bodies, body_point_mask
from services.perception.config import PerceptionConfig
from services.perception.detector import Box, Detector, fit_box, geometric_detector
from services.perception.geometry import points_in_convex
from services.perception.observation import Observation, observe
from services.perception.occupied_area import occupied_area, zeta_pose, zeta_r
from services.perception.prune import ground_mask, map_mask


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
                     sensor_xyz: np.ndarray, config: PerceptionConfig, columns: np.ndarray | None = None
                     ) -> list[np.ndarray]:
    """Merge residual fragments lying in a box's own occupied area U_Ak into that box (in place).

    Far objects are sampled more sparsely than the grid cell, so a car's far roof edge can
    split off as a few stray points; they lie inside the area the box's points already
    occupy or shadow (U_Ak from this sensor), so they belong to that obstacle.
    Returns the residual clusters left.
    """
    if not box_idx or not res_idx:
        return res_idx
    if columns is None:
        columns = np.full(pts.shape[0], -1, np.int32)
    areas: dict[int, np.ndarray] = {}
    left: list[np.ndarray] = []
    for c in res_idx:
        q = pts[c]
        lo, hi = q[:, :2].min(axis=0), q[:, :2].max(axis=0)
        for k, bi in enumerate(box_idx):
            b = pts[bi, :2]
            if (b.min(axis=0) > hi + 3.0).any() or (b.max(axis=0) < lo - 3.0).any():
                continue
            if k not in areas:
                areas[k] = occupied_area(pts[bi], sensor_xyz, sensor, "self", "obstacle", k,
                                         config.k_sigma, columns=columns[bi]).polygon_m
            if points_in_convex(q[:, :2], areas[k], config.cluster_cell_m).all():
                box_idx[k] = np.concatenate([box_idx[k], c])
                break
        else:
            left.append(c)
    return left


def perceive(ranges_m: np.ndarray, extra_points_m: np.ndarray | None, sensor: SensorModel, pose: Pose,
             static_map: SimMap | None, config: PerceptionConfig, body_pose: Pose | None = None,
             body: BodySize | None = None, known_bodies=(), column_start: int = 0,  # noqa: ANN001
             detector: Detector | None = None) -> Perception:
    """Perception of one scan: O(x, S) -> pruned O -> bodies explained -> boxes O^b_k and residual O^u.

    ``known_bodies``: vehicles that report themselves, as KnownBody or (vehicle_id,
    body_pose, BodySize[, sigma_pos_m, sigma_yaw_rad]); their points are explained (real),
    never boxes or residual. ``body_pose``/``body`` are the perceiving vehicle's own (its own
    returns, if any, are dropped). Raises ValueError on bad input.
    """
    if not isinstance(config, PerceptionConfig):
        raise ValueError("perceive needs a PerceptionConfig")
    obs = observe(ranges_m, extra_points_m, sensor, pose, column_start)
    pts, ch, col = obs.points_m, obs.channel, obs.column
    g = ground_mask(pts, config.zeta_z_m)
    keep = np.nonzero(~g)[0]
    w = map_mask(pts[keep], static_map, config.map_margin_m + sensor.noise_bound_m)
    keep = keep[~w]
    pts, ch, col = pts[keep], ch[keep], col[keep]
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
    det = detector or geometric_detector
    box_cl, res_cl = det(pts[rest], ch[rest], col[rest], sensor, obs.sensor_xyz, obs.yaw_rad, config)
    box_idx = [rest[c] for c in box_cl]
    res_idx = absorb_fragments(pts, box_idx, [rest[c] for c in res_cl], sensor, obs.sensor_xyz, config, col)
    boxes = [fit_box(pts[i], i) for i in box_idx]
    res_cl = res_idx
    residual = [c for c in res_cl if c.size >= config.min_residual_points]
    small = [c for c in res_cl if c.size < config.min_residual_points]
    clutter = np.concatenate(small) if small else np.zeros(0, np.int64)
    return Perception(obs, sensor, pose, pts, ch, col, boxes, bodies, residual, clutter,
                      int(g.sum()), int(w.sum()), tuple(kbs))
