"""Observation O(x, S): an organised scan at pose x to world-frame points (paper section 3.A)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from proto.scan import Pose, SensorModel


@dataclass(frozen=True, eq=False)
class Observation:
    """O(x, S) in the world frame, each point keeping its beam.

    ``channel``/``column`` index the full-scan beam of each point (-1 for off-grid extra
    points); ``ranges_m`` is the (channels x column_count) image it came from and
    ``column_start`` its first full-scan column.
    """

    points_m: np.ndarray
    channel: np.ndarray
    column: np.ndarray
    sensor_xyz: np.ndarray
    yaw_rad: float
    ranges_m: np.ndarray
    column_start: int


def _check_pose(pose: Pose) -> None:
    vals = (pose.x_m, pose.y_m, pose.z_m, pose.yaw_rad)
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
        raise ValueError(f"pose must be finite, got {pose}")


def observe(ranges_m: np.ndarray, extra_points_m: np.ndarray | None, sensor: SensorModel, pose: Pose,
            column_start: int = 0) -> Observation:
    """O(x, S): Cartesian points of scan S (ranges, NaN = no return) measured at pose x.

    Column c of ``ranges_m`` is full-scan column ``column_start + c`` (wrapping). Extra
    (off-grid) points are given in the sensor frame and transformed alike. Raises
    ValueError on a malformed scan or a non-finite pose: bad input never becomes "empty".
    """
    _check_pose(pose)
    r = np.asarray(ranges_m, dtype=np.float32)
    if r.ndim != 2 or r.shape[0] != sensor.channels or not (1 <= r.shape[1] <= sensor.columns):
        raise ValueError(f"ranges_m shape {r.shape} does not fit {sensor.channels} channels x "
                         f"<= {sensor.columns} columns")
    if not (0 <= column_start < sensor.columns):
        raise ValueError(f"column_start {column_start} outside [0, {sensor.columns})")
    if np.isinf(r).any() or (r < 0).any():
        raise ValueError("ranges_m must be finite and non-negative (NaN = no return)")
    valid = np.isfinite(r) & (r > 0) & (r <= sensor.max_range_m)
    ch, col = np.nonzero(valid)
    rv = r[ch, col].astype(np.float64)
    el = sensor.elevation_rad[ch]
    az = sensor.azimuth_rad(column_start, r.shape[1])[col] + pose.yaw_rad
    ce = np.cos(el) * rv
    pts = np.empty((rv.size, 3), dtype=np.float64)
    pts[:, 0] = pose.x_m + ce * np.cos(az)
    pts[:, 1] = pose.y_m + ce * np.sin(az)
    pts[:, 2] = pose.z_m + rv * np.sin(el)
    full_col = (column_start + col) % sensor.columns
    e = np.zeros((0, 3)) if extra_points_m is None else np.asarray(extra_points_m, dtype=np.float64).reshape(-1, 3)
    if e.shape[0]:
        if not np.isfinite(e).all():
            raise ValueError("extra_points_m must be finite")
        c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
        ew = np.empty_like(e)
        ew[:, 0] = pose.x_m + c * e[:, 0] - s * e[:, 1]
        ew[:, 1] = pose.y_m + s * e[:, 0] + c * e[:, 1]
        ew[:, 2] = pose.z_m + e[:, 2]
        pts = np.concatenate([pts, ew])
        ch = np.concatenate([ch, np.full(e.shape[0], -1)])
        full_col = np.concatenate([full_col, np.full(e.shape[0], -1)])
    return Observation(pts, ch.astype(np.int32), full_col.astype(np.int32),
                       np.array([pose.x_m, pose.y_m, pose.z_m]), float(pose.yaw_rad), r, int(column_start))
