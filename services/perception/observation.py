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


def _checked_ranges(ranges_m: np.ndarray, sensor: SensorModel, pose: Pose, column_start: int) -> np.ndarray:
    _check_pose(pose)
    r = np.asarray(ranges_m, dtype=np.float32)
    if r.ndim != 2 or r.shape[0] != sensor.channels or not (1 <= r.shape[1] <= sensor.columns):
        raise ValueError(f"ranges_m shape {r.shape} does not fit {sensor.channels} channels x "
                         f"<= {sensor.columns} columns")
    if not (0 <= column_start < sensor.columns):
        raise ValueError(f"column_start {column_start} outside [0, {sensor.columns})")
    if np.isinf(r).any() or (r < 0).any():
        raise ValueError("ranges_m must be finite and non-negative (NaN = no return)")
    return r


def _points(r: np.ndarray, extra_points_m: np.ndarray | None, sensor: SensorModel, pose: Pose, column_start: int,
            column_mask: np.ndarray | None, min_z_m: float | None) -> Observation:
    """World points of the beams (and extra points), optionally only in ``column_mask`` / above ``min_z_m``.

    Trigonometry per channel and per column (tables), not per point: the same values.
    """
    # (r > 0) is False for NaN and _checked_ranges refused infinities: the same mask as
    # isfinite(r) & (r > 0) & (r <= max range)
    valid = r > 0
    valid &= r <= sensor.max_range_m
    if column_mask is not None:
        valid &= column_mask[None, :]
    el = sensor.elevation_rad
    # z of every beam on the grid (the same per-point formula), then one flat pick of the
    # valid beams above min_z_m in row-major order (as np.nonzero lists them)
    r64 = r.astype(np.float64)
    zg = r64 * np.sin(el)[:, None]
    zg += pose.z_m  # (in place: the same sums as pose.z_m + r sin(el))
    if min_z_m is not None:
        valid &= zg > min_z_m
    flat = np.flatnonzero(valid)
    w = r.shape[1]
    if w & (w - 1) == 0:  # a power of two (e.g. a full 1024-column scan): the same quotient and remainder
        ch, col = flat >> (w.bit_length() - 1), flat & (w - 1)
    else:
        ch, col = np.divmod(flat, w)
    rv = r64.ravel()[flat]
    z = zg.ravel()[flat]
    az = sensor.azimuth_rad(column_start, r.shape[1]) + pose.yaw_rad
    ce = np.cos(el)[ch] * rv
    pts = np.empty((rv.size, 3), dtype=np.float64)
    # x = pose.x + ce cos(az), y = pose.y + ce sin(az): the same products and sums, in place
    t = np.cos(az)[col]
    t *= ce
    t += pose.x_m
    pts[:, 0] = t
    t = np.sin(az)[col]
    t *= ce
    t += pose.y_m
    pts[:, 1] = t
    pts[:, 2] = z
    if column_start + r.shape[1] <= sensor.columns:  # no wrap: the same values without the modulo
        full_col = col + column_start if column_start else col
    else:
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
        if min_z_m is not None:
            ew = ew[ew[:, 2] > min_z_m]
        pts = np.concatenate([pts, ew])
        ch = np.concatenate([ch, np.full(ew.shape[0], -1)])
        full_col = np.concatenate([full_col, np.full(ew.shape[0], -1)])
    return Observation(pts, ch.astype(np.int32), full_col.astype(np.int32),
                       np.array([pose.x_m, pose.y_m, pose.z_m]), float(pose.yaw_rad), r, int(column_start))


def observe(ranges_m: np.ndarray, extra_points_m: np.ndarray | None, sensor: SensorModel, pose: Pose,
            column_start: int = 0) -> Observation:
    """O(x, S): Cartesian points of scan S (ranges, NaN = no return) measured at pose x.

    Column c of ``ranges_m`` is full-scan column ``column_start + c`` (wrapping). Extra
    (off-grid) points are given in the sensor frame and transformed alike. Raises
    ValueError on a malformed scan or a non-finite pose: bad input never becomes "empty".
    """
    r = _checked_ranges(ranges_m, sensor, pose, column_start)
    return _points(r, extra_points_m, sensor, pose, column_start, None, None)


def observe_above(ranges_m: np.ndarray, extra_points_m: np.ndarray | None, sensor: SensorModel, pose: Pose,
                  zeta_z_m: float, column_start: int = 0, column_mask: np.ndarray | None = None) -> Observation:
    """O(x, S) without its ground (o^z <= zeta^z), only from the columns in ``column_mask``.

    The same points, in the same order, as observe() followed by ground removal, but ground
    and cropped beams are never turned into x-y points (``column_mask`` is over the columns
    of ``ranges_m``; extra points are kept if above the ground).
    """
    r = _checked_ranges(ranges_m, sensor, pose, column_start)
    if column_mask is not None and column_mask.shape != (r.shape[1],):
        raise ValueError(f"column_mask shape {column_mask.shape} does not fit {r.shape[1]} columns")
    return _points(r, extra_points_m, sensor, pose, column_start, column_mask, float(zeta_z_m))
