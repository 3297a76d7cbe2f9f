"""Ground free space and the ground threshold zeta^z: an obstacle of the guaranteed height
is never seen through, even where j's beams meet it only below zeta^z.

A return counts as an obstacle return only above zeta^z; below it, a hit on the obstacle
read as a ground sample of the ground-density run (visibility.view_radii /
dense_ground_reach: adjacent beams close enough to catch any obstacle of
``min_obstacle_height_m``). Now a return above the ground's noise band ends the column's
free space, and the criterion holds for the part of an obstacle above that band. A thin plate
of height H >= min_obstacle_height_m in front of neighbour j: a victim's return on its face
(between zeta^z and H) must not lie in j's free space (before the fix, j's free space
passed through 0.51-0.53 m adversarial objects that j's beams met only below 0.2 m, and
a neighbour "saw" PRA2 through a real object: gen-ao-2024-0004 / -0092)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import SensorModel
from services.fdii.visibility import free_space, in_free_space, margin_for

K = 3.0
ZETA_Z = 0.2
H_MIN = 0.5


def _sensor(channels: int, noise_bound: float, columns: int = 900) -> SensorModel:
    return SensorModel(np.deg2rad(np.linspace(10.0, -30.0, channels)), -math.pi, 2 * math.pi / columns, columns,
                       70.0, noise_bound, 0.0, 0.0)


def _plate_scan(s: SensorModel, h: float, dist_m: float, half_width_m: float, height_m: float) -> np.ndarray:
    """True ranges of a sensor at (0, 0, h) facing +x: flat ground and a thin vertical plate
    x = dist, |y| <= half_width, 0 <= z <= height."""
    el = s.elevation_rad[:, None]
    az = s.azimuth_start_rad + np.arange(s.columns)[None, :] * s.azimuth_step_rad
    with np.errstate(divide="ignore", invalid="ignore"):
        hd_face = np.where((np.cos(az) > 0) & (np.abs(dist_m * np.tan(az)) <= half_width_m), dist_m / np.cos(az), np.inf)
        z_face = h + hd_face * np.tan(el)
        r_face = np.where((z_face >= 0.0) & (z_face <= height_m), hd_face / np.cos(el), np.inf)
        r_ground = np.where(el < 0, h / np.sin(-el), np.inf)
    r = np.minimum(r_face, r_ground)
    return np.where(r <= s.max_range_m, r, np.nan).astype(np.float32)


@settings(max_examples=150, deadline=None)
@given(st.sampled_from([16, 32, 64]), st.floats(1.5, 2.3), st.floats(4.0, 40.0), st.floats(H_MIN, 0.8),
       st.floats(0.0, 0.09), st.floats(0.0, 1.0))
def test_an_obstacle_of_the_guaranteed_height_is_never_seen_through(channels: int, h: float, dist: float,
                                                                    height: float, noise: float, u: float) -> None:
    s = _sensor(channels, noise)
    fs = free_space(_plate_scan(s, h, dist, 0.6, height), s, np.array([0.0, 0.0, h]), 0.0, ZETA_Z, H_MIN)
    # a victim's return on the plate's face (any height above zeta^z: its x-y is the face)
    p = np.array([[dist, (u - 0.5) * 0.6]])
    d = np.hypot(p[:, 0], p[:, 1])
    assert not in_free_space(fs, p, margin_for(s, d, K))[0]


def test_on_clear_ground_the_reach_is_the_ground_criterion() -> None:
    """Where every return is ground, the free space is what the ground criterion gives (only
    the ground's noise band, twice the range error along the steepest beam, is taken off the
    heights): the fix costs no
    evidence where nothing stands below zeta^z."""
    from services.fdii.visibility import dense_ground_reach, view_radii

    for noise in (0.0, 0.06):
        s = _sensor(32, noise)
        r = _plate_scan(s, 1.9, 1e9, 0.0, 0.0)   # ground only
        fs = free_space(r, s, np.array([0.0, 0.0, 1.9]), 0.0, ZETA_Z, H_MIN)
        zn = (noise + 0.005) * math.sin(math.radians(30.0)) + 1e-4
        _, view = view_radii(s, 1.9 - 2 * zn, H_MIN - 2 * zn)
        assert fs.view_m == view
        assert np.array_equal(fs.free_m, np.minimum(dense_ground_reach(r, s, 1.9 - 2 * zn, H_MIN - 2 * zn, view),
                                                    view))
        assert fs.view_m >= 0.95 * view_radii(s, 1.9, H_MIN)[1]
