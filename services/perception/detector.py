"""Detector: boxes B_k and obstacle observations O^b_k(x, S) from clustered points.

The paper uses a learned 3-D detector; this is the interface plus a geometric default:
2-D grid connected components, and a cluster becomes a box when it fits the object
priors (point count, height, footprint size, and a surface prior: one return per beam).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from proto.scan import SensorModel
from services.perception.cluster import grid_components, split_labels
from services.perception.config import PerceptionConfig
from services.perception.geometry import oriented_rectangle


@dataclass(frozen=True, eq=False)
class Box:
    """Bounding box B_k with its points O^b_k(x, S).

    ``footprint_m`` (4, 2) CCW world polygon; ``center_m`` (3,); ``size_m`` (length, width,
    height); ``source`` is ``detector`` or ``body`` (a reported vehicle body, ``vehicle_id``).
    ``indices`` index the points in ``Perception.points_m``.
    """

    footprint_m: np.ndarray
    points_m: np.ndarray
    center_m: np.ndarray
    size_m: np.ndarray
    yaw_rad: float
    indices: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    source: str = "detector"
    vehicle_id: str = ""


def fit_box(points_m: np.ndarray, indices: np.ndarray | None = None, source: str = "detector",
            vehicle_id: str = "") -> Box:
    """Oriented box B_k around points: yaw from the principal axis of P(O^b_k), z from 0 to the top."""
    p = np.asarray(points_m, dtype=np.float64)
    xy = p[:, :2]
    c = xy.mean(axis=0)
    if p.shape[0] >= 2:
        cov = _cov_rows((xy - c).T)
        w, v = np.linalg.eigh(cov)
        ax = v[:, int(np.argmax(w))]
        yaw = math.atan2(ax[1], ax[0])
    else:
        yaw = 0.0
    cy, sy = math.cos(yaw), math.sin(yaw)
    loc = (xy - c) @ np.array([[cy, -sy], [sy, cy]])
    lo, hi = loc.min(axis=0), loc.max(axis=0)
    mid = 0.5 * (lo + hi)
    centre = c + np.array([cy * mid[0] - sy * mid[1], sy * mid[0] + cy * mid[1]])
    length, width = float(hi[0] - lo[0]), float(hi[1] - lo[1])
    top = float(p[:, 2].max())
    fp = oriented_rectangle(centre, length, width, yaw)
    return Box(fp, p, np.array([centre[0], centre[1], 0.5 * top]), np.array([length, width, top]), yaw,
               np.zeros(0, np.int64) if indices is None else indices, source, vehicle_id)


def _cov_rows(m: np.ndarray) -> np.ndarray:
    """np.cov(m) of a (2, n >= 2) float array: np.cov's own steps (copy, row means, centring,
    X X^T, times 1/(n - 1)) without its argument handling for weights and options."""
    x = np.array(m, ndmin=2, dtype=np.float64)
    x -= x.mean(axis=1)[:, None]
    c = np.dot(x, x.T.conj())
    c *= np.true_divide(1, x.shape[1] - 1)
    return c


def beams_hit(points_m: np.ndarray, channel: np.ndarray, column: np.ndarray, sensor: SensorModel,
              sensor_xyz: np.ndarray, yaw_rad: float) -> int:
    """Number of distinct beams (channel, column) a cluster's points lie on.

    On-grid points carry their beam; off-grid points are snapped to the nearest beam.
    """
    ch = channel.astype(np.int64).copy()
    col = column.astype(np.int64).copy()
    off = ch < 0
    if off.any():
        q = points_m[off]
        d = np.hypot(q[:, 0] - sensor_xyz[0], q[:, 1] - sensor_xyz[1])
        el = np.arctan2(q[:, 2] - sensor_xyz[2], d)
        order = np.argsort(sensor.elevation_rad)
        se = sensor.elevation_rad[order]
        pos = np.clip(np.searchsorted(se, el), 1, se.size - 1) if se.size > 1 else np.zeros(el.size, int)
        if se.size > 1:
            pos = np.where(np.abs(se[pos - 1] - el) < np.abs(se[pos] - el), pos - 1, pos)
        ch[off] = order[pos]
        az = np.arctan2(q[:, 1] - sensor_xyz[1], q[:, 0] - sensor_xyz[0]) - yaw_rad
        col[off] = np.round((az - sensor.azimuth_start_rad) / sensor.azimuth_step_rad).astype(np.int64) % sensor.columns
    return int(np.unique(ch * (sensor.columns + 1) + col).size)


class Detector(Protocol):
    """Detector interface: cluster index arrays that are boxes, given the obstacle points."""

    def __call__(self, points_m: np.ndarray, channel: np.ndarray, column: np.ndarray, sensor: SensorModel,
                 sensor_xyz: np.ndarray, yaw_rad: float, config: PerceptionConfig
                 ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Return (box clusters, residual clusters) as index arrays into ``points_m``."""
        ...


def fits_priors(box: Box, n_beams: int, config: PerceptionConfig, top_bound: float | None = None) -> bool:
    """Object priors of the geometric detector: count, height, footprint, one return per beam.

    Height: the highest return is at least ``min_box_height_m``, or (``top_bound``, the
    surface's sampled-top bound top_bound_m, with ``min_box_height_bound_m`` > 0) it can reach
    ``min_box_height_bound_m`` between the beams."""
    n = box.points_m.shape[0]
    length, width, top = (float(v) for v in box.size_m)
    tall = config.min_box_height_m <= top or (
        top_bound is not None and config.min_box_height_bound_m > 0 and top_bound >= config.min_box_height_bound_m)
    return (n >= config.min_box_points and tall and top <= config.max_box_height_m
            and length <= config.max_box_length_m and width <= config.max_box_width_m
            and n <= config.max_points_per_beam * max(n_beams, 1))


def top_bound_m(points_m: np.ndarray, channel: np.ndarray, sensor: SensorModel, sensor_xyz: np.ndarray) -> float:
    """The highest a cluster's surface can reach, from the sampling: per point, the height of
    the next beam above the point's own beam at the point's horizontal distance (within the
    range noise bound), maximised over the points.

    A surface taller than that at a point would have returned the beam above it too (that
    return, on the surface, would be the higher point), so the highest return can lie up to
    one vertical beam gap below the true top: at 25 m a 16-channel LiDAR's gap is 1.2 m, and
    a 1.1 m box can be hit only up to 0.3 m. inf when a point lies on the top beam (nothing
    above it bounds the surface). Off-grid points take the beam nearest in elevation. (Where
    the beam above met an occluder in front of the cluster, the surface is not bounded
    there and the bound is low: the detector then errs as the highest return alone does.)"""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if p.shape[0] == 0:
        return -math.inf
    el = np.asarray(sensor.elevation_rad, dtype=np.float64)
    order = np.argsort(el)
    se = el[order]
    rank = np.empty(el.size, dtype=np.int64)
    rank[order] = np.arange(el.size)
    d = np.hypot(p[:, 0] - sensor_xyz[0], p[:, 1] - sensor_xyz[1])
    ch = np.asarray(channel, dtype=np.int64)
    r = rank[np.clip(ch, 0, el.size - 1)]
    off = ch < 0
    if off.any():
        e = np.arctan2(p[off, 2] - sensor_xyz[2], d[off])
        pos = np.clip(np.searchsorted(se, e), 1, se.size - 1) if se.size > 1 else np.zeros(e.size, np.int64)
        if se.size > 1:
            pos = np.where(np.abs(se[pos - 1] - e) < np.abs(se[pos] - e), pos - 1, pos)
        r[off] = pos
    if (r >= el.size - 1).any():
        return math.inf
    up = se[r + 1]
    z = sensor_xyz[2] + (d + sensor.noise_bound_m * np.sign(up)) * np.tan(up)   # d within the noise bound
    return float(z.max())


def geometric_detector(points_m: np.ndarray, channel: np.ndarray, column: np.ndarray, sensor: SensorModel,
                       sensor_xyz: np.ndarray, yaw_rad: float, config: PerceptionConfig
                       ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Default detector: grid connected components; clusters fitting the priors are boxes."""
    boxes, rest, _ = detect_with_fits(points_m, channel, column, sensor, sensor_xyz, yaw_rad, config)
    return boxes, rest


def detect_with_fits(points_m: np.ndarray, channel: np.ndarray, column: np.ndarray, sensor: SensorModel,
                     sensor_xyz: np.ndarray, yaw_rad: float, config: PerceptionConfig
                     ) -> tuple[list[np.ndarray], list[np.ndarray], list[Box]]:
    """geometric_detector plus the fitted B_k of each box cluster (so it is not fitted twice)."""
    labels, k = grid_components(points_m[:, :2], config.cluster_cell_m)
    boxes: list[np.ndarray] = []
    fits: list[Box] = []
    rest: list[np.ndarray] = []
    for idx in split_labels(labels, k):
        if idx.size >= config.min_box_points:
            b = fit_box(points_m[idx])
            nb = beams_hit(points_m[idx], channel[idx], column[idx], sensor, sensor_xyz, yaw_rad)
            tb = (top_bound_m(points_m[idx], channel[idx], sensor, sensor_xyz)
                  if config.min_box_height_bound_m > 0 and float(b.size_m[2]) < config.min_box_height_m else None)
            if fits_priors(b, nb, config, tb):
                boxes.append(idx)
                fits.append(b)
                continue
        rest.append(idx)
    return boxes, rest, fits
