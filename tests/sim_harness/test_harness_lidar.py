"""LiDAR model: ranges, own body, object ids, drop-off, noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from proto.scan import BodySize
from sim_harness.lidar import (LidarCaster, LidarConfig, box_mesh, cylinder_mesh, make_request, own_body_skip_m,
                               ray_directions, sensor_model)

GROUND = box_mesh("ground", 0, 0, 0, 400, 400, 0.1, z0_m=-0.1)


def _cast(cfg, dynamic, statics=(), x=0.0, y=0.0, yaw=0.0, seed=0):
    caster = LidarCaster([GROUND, *statics])
    req = make_request(cfg, BodySize(), x, y, yaw)
    return caster.cast(dynamic, [req], np.random.default_rng(seed))[0]


def test_defaults_match_the_issue():
    cfg = LidarConfig()
    assert cfg.channels == 32 and cfg.columns == 1800 and cfg.range == 50.0 and cfg.height == 1.8
    sm = sensor_model(cfg)
    assert sm.channels == 32 and math.isclose(math.degrees(sm.elevation_rad[0]), 10.0)
    assert math.isclose(math.degrees(sm.elevation_rad[-1]), -30.0)
    assert LidarConfig(horizontal_resolution=None, points_per_second=32 * 1024 * 10,
                       rotation_frequency=10).columns == 1024


def test_wall_at_known_distance():
    cfg = LidarConfig(channels=16, horizontal_resolution=0.5)
    wall = box_mesh("wall", 10.25, 0, 0, 0.5, 40, 4)  # face at x = 10
    s = _cast(cfg, [box_mesh("A", 0, 0, 0, 4.7, 1.9, 1.5)], [wall])
    az = cfg.azimuth_start_rad + cfg.azimuth_step_rad * np.arange(cfg.columns)
    col = int(np.argmin(np.abs(az)))
    el = cfg.elevation_rad
    on_wall = s.object_ids()[:, col] == "wall"
    assert on_wall.sum() >= 5
    expect = 10.0 / (np.cos(el) * np.cos(az[col]))
    err = s.ranges_m[on_wall, col] - expect[on_wall]
    assert np.all(np.abs(err) <= 3 * cfg.noise_stddev + 1e-4)
    assert 0.005 < np.std(err) < 0.04


def test_own_body_is_not_hit_but_others_are():
    cfg = LidarConfig(channels=16, horizontal_resolution=0.5)
    skip = own_body_skip_m(cfg, BodySize())
    assert (skip > 0).sum() > 0  # downward rays would hit the roof
    own = box_mesh("A", 0, 0, 0, 4.7, 1.9, 1.5)
    other = box_mesh("B", 8, 0, 0, 4.7, 1.9, 1.5)
    s = _cast(cfg, [own, other])
    ids = s.object_ids()
    assert not (ids == "A").any()
    assert (ids == "B").sum() > 20 and (ids == "ground").sum() > 100
    # a second sensor sitting on B does see A
    caster = LidarCaster([GROUND])
    sb = caster.cast([own, other], [make_request(cfg, BodySize(), 8, 0, math.pi)], np.random.default_rng(0))[0]
    assert (sb.object_ids() == "A").sum() > 20 and not (sb.object_ids() == "B").any()


def test_object_ids_and_range_limit():
    cfg = LidarConfig(channels=16, horizontal_resolution=0.5, range=20.0)
    near = cylinder_mesh("ped", 6, 0, 0.3, 1.8)
    far = cylinder_mesh("far", 30, 0, 0.3, 1.8)
    s = _cast(cfg, [near, far])
    ids = s.object_ids()
    assert (ids == "ped").sum() > 5 and not (ids == "far").any()
    ped = ids == "ped"
    pts_r = s.ranges_m[ped]
    assert np.all((pts_r > 5.5) & (pts_r < 6.5))
    assert np.nanmax(s.ranges_m) <= 20.0 + 3 * cfg.noise_stddev
    assert np.isnan(s.ranges_m[ids == ""]).all()
    assert s.ranges_m.dtype == np.float32 and s.ranges_m.shape == (16, 720)


def test_general_and_intensity_dropoff():
    base = dict(channels=16, horizontal_resolution=0.5)
    full = _cast(LidarConfig(**base), [])
    half = _cast(LidarConfig(**base, dropoff_general_rate=0.5), [])
    n_full, n_half = np.isfinite(full.ranges_m).sum(), np.isfinite(half.ranges_m).sum()
    assert 0.45 < n_half / n_full < 0.55
    dim = cylinder_mesh("dim", 6, 0, 0.5, 1.8, reflectivity=0.05)
    bright = cylinder_mesh("bright", -6, 0, 0.5, 1.8)
    cfg = LidarConfig(**base, dropoff_zero_intensity=0.9)
    s = _cast(cfg, [dim, bright])
    ref = _cast(LidarConfig(**base, dropoff_zero_intensity=0.0), [dim, bright])
    ids, rids = s.object_ids(), ref.object_ids()
    assert (ids == "bright").sum() == (rids == "bright").sum()
    # I = 0.05 exp(-0.004 d) << limit: keep probability about 1 - 0.9 * (1 - 0.06)
    ratio = (ids == "dim").sum() / (rids == "dim").sum()
    assert 0.05 < ratio < 0.3


def test_ray_directions_are_unit_and_oriented():
    cfg = LidarConfig(channels=4, horizontal_resolution=45.0, upper_fov=0.0, lower_fov=-30.0)
    d = ray_directions(cfg)
    assert d.shape == (4, 8, 3) and np.allclose(np.linalg.norm(d, axis=-1), 1)
    assert np.allclose(d[0, 0], [-1, 0, 0], atol=1e-9)  # column 0 looks backwards (azimuth -pi)
    assert np.allclose(d[0, 4], [1, 0, 0], atol=1e-9)
    assert np.allclose(d[0, 6], [0, 1, 0], atol=1e-9)  # +y is left


def test_config_validation():
    with pytest.raises(ValueError):
        LidarConfig(channels=0)
    with pytest.raises(ValueError):
        LidarConfig(points_per_second=1000, rotation_frequency=10)  # both ways given
    with pytest.raises(ValueError):
        LidarConfig(upper_fov=-40.0)


def test_ground_shortcut_is_exact():
    cfg = LidarConfig(channels=32, horizontal_resolution=0.5, noise_stddev=0.0)
    statics = [GROUND, box_mesh("wall", 0, 9.0, 0, 60, 0.5, 4)]
    dyn = [box_mesh("A", 0, 0, 0.3, 4.7, 1.9, 1.5), box_mesh("B", 9, 2, 0.0, 4.7, 1.9, 1.5),
           cylinder_mesh("ped", -5, -3, 0.3, 1.8), box_mesh("low", 4, -4, 0.5, 1.0, 0.8, 0.3)]
    req = make_request(cfg, BodySize(), 0, 0, 0.3)
    slow = LidarCaster(statics).cast(dyn, [req], np.random.default_rng(1))[0]
    fast = LidarCaster(statics, ground_index=0).cast(dyn, [req], np.random.default_rng(1))[0]
    assert np.array_equal(slow.object_index, fast.object_index)
    assert np.allclose(slow.ranges_m, fast.ranges_m, atol=2e-4, equal_nan=True)
