"""The vehicle's frame ring and the column window a neighbour's ROI needs."""

import math

import numpy as np

from proto.scan import BodySize, Pose, ScanFrame, SensorModel
from proto.sim import SimLidar
from services.node.frames import FrameRing, StoredFrame, column_window, crop


def _lidar(stamp_ns=0, x=0.0, y=0.0, yaw=0.0, columns=1800, extra=None):
    s = SensorModel(np.radians(np.linspace(10, -30, 8)), -math.pi, 2 * math.pi / columns, columns, 50.0, 0.06)
    r = np.full((8, columns), 10.0, np.float32)
    return SimLidar("A", stamp_ns // 10**8, stamp_ns, Pose(x, y, 1.8, yaw), Pose(x, y, 0, yaw), BodySize(), s, r,
                    np.zeros((0, 3), np.float32) if extra is None else extra)


def _covers(lidar, start, count, xy):
    az = math.atan2(xy[1] - lidar.pose.y_m, xy[0] - lidar.pose.x_m) - lidar.pose.yaw_rad
    s = lidar.sensor
    c = round((az - s.azimuth_start_rad) / s.azimuth_step_rad) % s.columns
    return (c - start) % s.columns < count


def test_window_covers_every_point_of_the_roi_and_is_small():
    rng = np.random.default_rng(3)
    for _ in range(200):
        li = _lidar(x=rng.uniform(-20, 20), y=rng.uniform(-20, 20), yaw=rng.uniform(-4, 4))
        x0, y0 = rng.uniform(-30, 30, 2)
        roi = (x0, y0, x0 + rng.uniform(0.5, 6), y0 + rng.uniform(0.5, 6))
        start, count = column_window(li, roi)
        pts = np.column_stack([rng.uniform(roi[0], roi[2], 50), rng.uniform(roi[1], roi[3], 50)])
        assert all(_covers(li, start, count, p) for p in pts)
        inside = roi[0] <= li.pose.x_m <= roi[2] and roi[1] <= li.pose.y_m <= roi[3]
        assert inside or count <= li.sensor.columns // 2 + 10


def test_no_roi_or_sensor_inside_gives_full_scan():
    li = _lidar()
    assert column_window(li, None) == (0, 1800)
    assert column_window(li, (-1, -1, 1, 1)) == (0, 1800)


def test_crop_wraps_and_keeps_off_grid_returns_in_window():
    extra = np.array([[5.0, 0.1, 0.5], [-5.0, 0.0, 0.5]], np.float32)  # ahead, behind
    li = _lidar(extra=extra)
    start, count = column_window(li, (4.0, -1.0, 6.0, 1.0))
    ranges, kept = crop(li, start, count)
    assert ranges.shape == (8, count)
    assert kept.shape == (1, 3) and kept[0, 0] == 5.0
    ranges, kept = crop(li, 1790, 20)  # wraps around the seam
    assert ranges.shape == (8, 20)


def test_ring_nearest_and_history():
    ring = FrameRing(history_s=1.0)
    for k in range(20):
        li = _lidar(stamp_ns=k * 10**8)
        ring.append(StoredFrame(li, ScanFrame("A", k, li.stamp_ns, li.pose, li.body_pose, li.body, li.sensor,
                                              b"", 0, li.sensor.columns)))
    assert len(ring) == 11  # 1 s of 10 Hz frames, inclusive
    assert ring.nearest(int(1.54e9)).lidar.stamp_ns == int(1.5e9)
    assert ring.nearest(int(0.1e9)).lidar.stamp_ns == int(0.9e9)
    assert ring.nearest(int(10e9)) is None
    assert ring.nearest(int(1.95e9), wait_s=0.01).lidar.stamp_ns == int(1.9e9)
