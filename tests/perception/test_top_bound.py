"""detector.top_bound_m: the highest a sampled surface can reach is never below its true top.

The geometric detector's height prior reads the highest return, which lies up to one
vertical beam gap below the true top: the FPR of issue 9 (139 frames of the 600-scene
suite) were 0.81-1.51 m parked boxes that 16- and 32-channel LiDARs at 13-52 m hit only up
to 0.21-0.50 m. A thin plate of height H in front of the sensor, scanned exactly: the
bound from its returns is >= H, and with ``min_box_height_bound_m`` the detector boxes a
plate taller than that bound's threshold however low its highest return.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from proto.scan import SensorModel
from services.perception.config import PerceptionConfig
from services.perception.detector import detect_with_fits, top_bound_m


def _sensor(channels: int, noise_bound: float, columns: int = 1800) -> SensorModel:
    return SensorModel(np.deg2rad(np.linspace(10.0, -30.0, channels)), -math.pi, 2 * math.pi / columns, columns,
                       80.0, noise_bound, 0.0, 0.0)


def _plate_points(s: SensorModel, h: float, dist_m: float, half_width_m: float, height_m: float):
    """Returns (points, channel, column) of a thin vertical plate x = dist, |y| <= half width,
    0 <= z <= height, scanned exactly from (0, 0, h) facing +x (ground not included)."""
    el = s.elevation_rad[:, None]
    az = s.azimuth_start_rad + np.arange(s.columns)[None, :] * s.azimuth_step_rad
    with np.errstate(divide="ignore", invalid="ignore"):
        hd = np.where((np.cos(az) > 0) & (np.abs(dist_m * np.tan(az)) <= half_width_m), dist_m / np.cos(az), np.inf)
        z = h + hd * np.tan(el)
        hit = np.isfinite(hd) & (z >= 0.0) & (z <= height_m)
    ch, col = np.nonzero(hit)
    hd_h = np.broadcast_to(hd, hit.shape)[ch, col]
    a = az[0, col]
    pts = np.stack([hd_h * np.cos(a), hd_h * np.sin(a), z[ch, col]], axis=1)
    return pts, ch.astype(np.int64), col.astype(np.int64)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([16, 32, 64]), st.floats(1.5, 2.3), st.floats(3.0, 60.0), st.floats(0.25, 2.0),
       st.floats(0.0, 0.09))
def test_the_bound_is_never_below_the_true_top(channels: int, h: float, dist: float, height: float,
                                               noise: float) -> None:
    s = _sensor(channels, noise)
    pts, ch, _ = _plate_points(s, h, dist, 0.8, height)
    assume(pts.shape[0] > 0)
    assert top_bound_m(pts, ch, s, np.array([0.0, 0.0, h])) >= height - 1e-9
    assert pts[:, 2].max() <= height + 1e-9


def test_a_point_on_the_top_beam_is_unbounded() -> None:
    s = _sensor(16, 0.03)
    assert top_bound_m(np.array([[5.0, 0.0, 2.5]]), np.array([0]), s, np.array([0.0, 0.0, 1.8])) == math.inf


def test_off_grid_points_take_the_nearest_beam() -> None:
    s = _sensor(16, 0.0)
    pts, ch, _ = _plate_points(s, 2.0, 20.0, 0.8, 1.0)
    on = top_bound_m(pts, ch, s, np.array([0.0, 0.0, 2.0]))
    off = top_bound_m(pts, np.full(ch.size, -1), s, np.array([0.0, 0.0, 2.0]))
    assert on == off


def test_the_detector_boxes_an_undersampled_box_only_with_the_bound() -> None:
    """A 1.1 m plate 25 m ahead of a 16-channel LiDAR at 1.9 m: hit only up to ~0.35 m."""
    s = _sensor(16, 0.03)
    xyz = np.array([0.0, 0.0, 1.9])
    pts, ch, col = _plate_points(s, 1.9, 25.0, 0.8, 1.1)
    keep = pts[:, 2] > 0.2                                        # above zeta^z: the obstacle points
    pts, ch, col = pts[keep], ch[keep], col[keep]
    assert pts.shape[0] >= 8 and pts[:, 2].max() < 0.5           # below the height prior
    boxes, rest, _ = detect_with_fits(pts, ch, col, s, xyz, 0.0, PerceptionConfig())
    assert not boxes and rest
    boxes, rest, _ = detect_with_fits(pts, ch, col, s, xyz, 0.0, PerceptionConfig(min_box_height_bound_m=0.8))
    assert len(boxes) == 1 and not rest
    # a plate whose top cannot reach the threshold stays residual
    low, lch, lcol = _plate_points(s, 1.9, 8.0, 0.8, 0.45)
    k = low[:, 2] > 0.2
    assert top_bound_m(low[k], lch[k], s, xyz) < 0.8
    boxes, _, _ = detect_with_fits(low[k], lch[k], lcol[k], s, xyz, 0.0, PerceptionConfig(min_box_height_bound_m=0.8))
    assert not boxes
