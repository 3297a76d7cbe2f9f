"""in_free_space under pose error: silence is evidence only across the whole lateral window.

A pole of radius r at distance D straight ahead of neighbour j (truly at the origin). j's
stated position is off by up to k sigma_pos across its ray, its yaw by up to k sigma_yaw:
the pole's columns in j's scan are then not the columns that bracket the pole's stated
bearing. A point on the pole's face (a real return of the victim, within the victim's
bound) must never be read as seen through (visibility.in_free_space's lateral window)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import SensorModel
from services.fdii.visibility import _min_table, free_space, in_free_space, margin_for, window_min

K = 3.0
HEIGHT_M = 2.0


def _sensor(sig_pos: float, sig_yaw: float, columns: int = 1800) -> SensorModel:
    return SensorModel(np.deg2rad(np.linspace(10.0, -30.0, 64)), -math.pi, 2 * math.pi / columns, columns,
                       60.0, 0.03, sig_pos, sig_yaw)


def _pole_scan(s: SensorModel, dist_m: float, radius_m: float) -> np.ndarray:
    """True ranges of a sensor at (0, 0, HEIGHT_M) facing +x: the ground and a 3 m pole at (dist, 0)."""
    el = s.elevation_rad[:, None]
    az = s.azimuth_start_rad + np.arange(s.columns)[None, :] * s.azimuth_step_rad
    lat = dist_m * np.sin(az)
    with np.errstate(divide="ignore", invalid="ignore"):
        h_pole = np.where((np.abs(lat) < radius_m) & (np.cos(az) > 0),
                          dist_m * np.cos(az) - np.sqrt(np.maximum(radius_m ** 2 - lat ** 2, 0.0)), np.inf)
        r_pole = h_pole / np.cos(el)
        z = HEIGHT_M + r_pole * np.sin(el)
        r_pole = np.where((z >= 0.0) & (z <= 3.0), r_pole, np.inf)
        r_ground = np.where(el < 0, HEIGHT_M / np.sin(-el), np.inf)
    r = np.minimum(r_pole, r_ground)
    return np.where(r <= s.max_range_m, r, np.nan).astype(np.float32)


@settings(max_examples=80, deadline=None)
@given(st.floats(6.0, 20.0), st.floats(0.05, 0.3), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0),
       st.floats(0.0, 0.3), st.floats(0.0, math.radians(0.3)))
def test_a_real_surface_is_never_seen_through_within_the_pose_bound(dist: float, radius: float, u_pos: float,
                                                                     u_yaw: float, sig_pos: float,
                                                                     sig_yaw: float) -> None:
    s = _sensor(sig_pos, sig_yaw)
    ranges = _pole_scan(s, dist, radius)
    # j's stated pose: off across the ray by u_pos k sigma_pos, in yaw by u_yaw k sigma_yaw
    stated = np.array([0.0, u_pos * K * sig_pos, HEIGHT_M])
    fs = free_space(ranges, s, stated, u_yaw * K * sig_yaw, 0.2, 0.5)
    p = np.array([[dist - radius, 0.0]])                     # on the pole's face, where it truly is
    d = np.hypot(p[:, 0] - stated[0], p[:, 1] - stated[1])
    assert not in_free_space(fs, p, margin_for(s, d, K))[0]


def test_without_pose_error_the_window_is_the_bracketing_columns() -> None:
    s = _sensor(0.0, 0.0)
    fs = free_space(_pole_scan(s, 10.0, 0.2), s, np.array([0.0, 0.0, HEIGHT_M]), 0.0, 0.2, 0.5)
    xy = np.array([[10.5, 3.0], [5.0, -0.9], [9.8, 0.0], [12.0, 0.4]])
    d = np.hypot(xy[:, 0], xy[:, 1])
    m = margin_for(s, d, K)
    old = ((d >= fs.near_m + m) & (d + m <= np.minimum(fs.free_m[np.floor(
        (np.arctan2(xy[:, 1], xy[:, 0]) - s.azimuth_start_rad) / s.azimuth_step_rad).astype(int) % s.columns],
        fs.free_m[(np.floor((np.arctan2(xy[:, 1], xy[:, 0]) - s.azimuth_start_rad) / s.azimuth_step_rad)
                   .astype(int) + 1) % s.columns])))
    assert np.array_equal(in_free_space(fs, xy, m), old)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 70), st.integers(-200, 200), st.integers(1, 160), st.integers(0, 2 ** 31))
def test_window_min_is_the_minimum_of_the_circular_window(n: int, lo: int, length: int, seed: int) -> None:
    v = np.random.default_rng(seed).random(n)
    ref = min(v[(lo + i) % n] for i in range(min(length, n)))
    assert window_min(_min_table(v), n, np.array([lo]), np.array([lo + length - 1]))[0] == ref
