"""Moving obstacles: a polygon marked ``moving`` grows by c (age + t dt) in the DCBF
(services.control.mpc, module doc), so the car keeps clear of where a walking pedestrian may
be, not only of where FDII last saw it."""

from __future__ import annotations

import numpy as np
import pytest

from services.control import MpcConfig, SafeController, double_integrator
from services.control import polygons as poly

START, GOAL = np.array([-14.34, 137.05]), np.array([-5.00, 135.25])
DT, FRAME = 0.03, 0.1


def crossing(ctrl, speed_mps: float, start=(-8.0, 132.0), radius=0.3, steps=500):
    """A pedestrian disc walking +y at ``speed_mps`` across the car's path, observed once per
    100 ms LiDAR frame (the polygon is where it was at the frame's stamp). Returns the
    smallest distance between the car's disc (ego radius) and the true pedestrian, over the
    steps where the car moved, and whether the goal was reached."""
    model = double_integrator(DT)
    x = np.r_[START, 0.0, 0.0]
    worst, reached = np.inf, False
    for k in range(steps):
        t = k * DT
        t_frame = np.floor(t / FRAME + 1e-9) * FRAME
        seen = poly.regular_polygon((start[0], start[1] + speed_mps * t_frame), radius, 12)
        res = ctrl.step(x, [seen], GOAL, [True], t - t_frame)
        xn = model.f(x, res.u)
        true_now = poly.regular_polygon((start[0], start[1] + speed_mps * (t + DT)), radius, 12)
        if np.linalg.norm(xn[:2] - x[:2]) > 1e-6:
            d = poly.segment_distance(x[:2], xn[:2], true_now) - ctrl.config.ego_radius_m
            worst = min(worst, d)
        x = xn
        if np.linalg.norm(x[:2] - GOAL) < 0.05:
            reached = True
            break
    return worst, reached


@pytest.mark.parametrize("speed", [0.8, 1.2, 1.5])
def test_crossing_pedestrian_never_reached_by_the_moving_car(speed):
    """With the speed bound the car never moves into the true pedestrian (the polygon it is
    given lags by up to one frame); it still reaches the goal once the pedestrian has passed."""
    ctrl = SafeController(MpcConfig(prebuild=False, ego_radius_m=1.0))
    worst, reached = crossing(ctrl, speed)
    assert worst >= 0.0, worst
    assert reached


def test_the_static_model_lets_the_car_graze_a_crossing_pedestrian():
    """The paper's static model (c = 0) on the same scene: the car moves into the true
    pedestrian's disc (what the bound above prevents)."""
    ctrl = SafeController(MpcConfig(prebuild=False, ego_radius_m=1.0, obstacle_speed_mps=0.0))
    worst, _ = crossing(ctrl, 1.5)
    assert worst < 0.0


def test_moving_polygon_is_grown_by_speed_times_age():
    cfg = MpcConfig(prebuild=False, ego_radius_m=1.0, obstacle_speed_mps=1.5, obstacle_lookahead_s=0.3)
    square = poly.regular_polygon((0.0, 0.0), 1.0, 4, np.pi / 4)     # faces at |x|, |y| = 1
    x = np.array([5.0, 0.0, 0.0, 0.0])                               # hbar = 5 - 1 - r = 3
    static = SafeController(cfg).step(x, [square], np.array([10.0, 0.0]))
    walking = SafeController(cfg).step(x, [square], np.array([10.0, 0.0]), [True], 0.1)
    wall = SafeController(cfg).step(x, [square], np.array([10.0, 0.0]), [False], 0.1)
    assert static.min_hbar == pytest.approx(3.0)
    assert walking.min_hbar == pytest.approx(3.0 - 1.5 * 0.1)
    assert wall.min_hbar == pytest.approx(3.0)
    early = SafeController(cfg).step(x, [square], np.array([10.0, 0.0]), [True], -0.05)
    assert early.min_hbar == pytest.approx(3.0)                      # clock skew counts as age 0


@pytest.mark.parametrize("moving, age", [([True, False], 0.0), ([True], float("nan")), ([True], float("inf"))])
def test_bad_motion_input_brakes_with_a_reason(moving, age):
    ctrl = SafeController(MpcConfig(prebuild=False))
    res = ctrl.step(np.array([5.0, 0.0, 1.0, 0.0]), [poly.regular_polygon((0.0, 0.0), 1.0, 6)],
                    np.array([10.0, 0.0]), moving, age)
    assert res.degraded and res.reason.startswith("bad input")


def test_config_rejects_a_negative_speed_bound():
    with pytest.raises(ValueError, match="obstacle_speed_mps"):
        MpcConfig(obstacle_speed_mps=-1.0)
    with pytest.raises(ValueError, match="obstacle_lookahead_s"):
        MpcConfig(obstacle_lookahead_s=float("nan"))
