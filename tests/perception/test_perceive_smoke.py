"""Smoke tests of perceive(): input validation and the paper's attack-free scene."""

import math

import numpy as np
import pytest

from proto.scan import Pose, SensorModel
from services.perception import PerceptionConfig, perceive


def _sensor(ch=16, cols=360):
    return SensorModel(np.deg2rad(np.linspace(5, -25, ch)), -math.pi, 2 * math.pi / cols, cols, 50.0, 0.06)


def test_nan_pose_raises():
    with pytest.raises(ValueError):
        Pose(float("nan"), 0.0)


def test_bad_shape_raises():
    s = _sensor()
    with pytest.raises(ValueError):
        perceive(np.zeros((3, 3), np.float32), None, s, Pose(0, 0, 1.8, 0), None, PerceptionConfig())


def test_config_validation():
    with pytest.raises(ValueError):
        PerceptionConfig(zeta_z_m=float("nan"))
    with pytest.raises(ValueError):
        PerceptionConfig(cluster_cell_m=0.0)


def test_empty_scan_no_boxes():
    s = _sensor()
    p = perceive(np.full((16, 360), np.nan, np.float32), None, s, Pose(0, 0, 1.8, 0), None, PerceptionConfig())
    assert p.boxes == [] and p.residual_points_m.shape == (0, 3)
