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
    with pytest.raises(ValueError, match="hold_jitter_m"):
        MpcConfig(hold_jitter_m=-0.01)


def approaching(ctrl, speed_mps: float, gap_m: float, steps: int = 150):
    """A car at rest ``gap_m`` (plus its radius) below a pedestrian disc that walks straight at
    it (-y) at ``speed_mps``, observed once per 100 ms frame; the goal is where the car stands.
    Returns the smallest distance between the car's disc and the true pedestrian."""
    model = double_integrator(DT)
    r = ctrl.config.ego_radius_m
    x = np.array([0.0, 0.0, 0.0, 0.0])
    start = np.array([0.0, r + 0.3 + gap_m])
    worst = np.inf
    for k in range(steps):
        t = k * DT
        t_frame = np.floor(t / FRAME + 1e-9) * FRAME
        seen = poly.regular_polygon(start + [0.0, -speed_mps * t_frame], 0.3, 12)
        res = ctrl.step(x, [seen], np.zeros(2), [True], t - t_frame)
        x = model.f(x, res.u)
        true_now = poly.regular_polygon(start + [0.0, -speed_mps * (t + DT)], 0.3, 12)
        worst = min(worst, poly.segment_distance(x[:2], x[:2], true_now) - r)
    return worst


@pytest.mark.parametrize("speed", [0.8, 1.2])
def test_a_waiting_car_backs_off_a_pedestrian_walking_at_it(speed):
    """The car stands where it wants to be, 0.3 m outside its margin, and a pedestrian walks
    straight at it: it is not held at its depth (the former static-margin fallback re-based
    the margin every step and the pedestrian walked 2.5 m deep into the car's disc): it backs
    off, and the pedestrian never reaches the disc."""
    ctrl = SafeController(MpcConfig(prebuild=False, ego_radius_m=2.5))
    assert approaching(ctrl, speed, 0.3) > 0.0


def test_slack_is_zero_when_the_walking_speed_bound_can_be_kept():
    """The exact penalty: far from the polygon (feasible hard problem) no relaxation, the
    reason stays empty; a car driving at 3 m/s at a polygon that may walk at it from 1.2 m
    cannot keep the bound: it is relaxed (least violation), not braked."""
    cfg = MpcConfig(prebuild=False, ego_radius_m=1.0)
    square = poly.regular_polygon((0.0, 0.0), 0.5, 4, np.pi / 4)
    far = SafeController(cfg).step(np.array([-8.0, 0.0, 1.0, 0.0]), [square],
                                   np.array([-12.0, 0.0]), [True], 0.05)
    assert not far.degraded and far.reason == ""
    near = SafeController(cfg).step(np.array([-2.7, 0.0, 3.0, 0.0]), [square], np.array([5.0, 0.0]),
                                    [True], 0.05)
    assert not near.degraded and "relaxed by" in near.reason
    assert near.u[0] < 0.0                                          # it brakes as hard as it can


def test_more_polygons_than_slots_keeps_a_reachable_one():
    """FaceCache with more polygons than max_polygons: if only unreachable ones lie beyond the
    first P they are dropped (exact); a reachable one beyond them is never dropped silently:
    it ends up in the merged superset."""
    from services.control.faces import FaceCache

    cache = FaceCache(max_polygons=2, max_faces=16, ego_radius_m=1.0)
    s0 = np.zeros(2)
    near = [poly.regular_polygon((3.0, 0.0), 0.5, 6), poly.regular_polygon((-3.0, 0.0), 0.5, 6)]
    far = poly.regular_polygon((40.0, 0.0), 0.5, 6)
    close = poly.regular_polygon((0.0, 2.5), 0.5, 6)
    reach = np.full(3, 10.0)
    A, B, _, _ = cache(near + [far], s0, None, reach)
    assert len(B) == 2 and np.allclose(B, cache(near, s0)[1])      # the far one dropped
    A, B, _, _ = cache([near[0], far, close], s0, None, reach)
    assert len(B) == 2
    hb = (A @ np.array([0.0, 1.5]) + B).max(axis=1)                 # a point next to `close`
    assert hb.min() < 0.0                                           # still covered


def test_a_merged_superset_never_mixes_a_wall_with_moving_content():
    """Review of the merge: with more reachable polygons than slots, the walls (speed 0, hard
    rows) and the moving polygons (speed > 0, rows the least-violation slack relaxes) are
    merged apart, so no wall's rows become soft; every input stays covered by a polygon of at
    least its own speed (the walls' hull may cover the pedestrian between them too)."""
    from services.control.faces import FaceCache

    cache = FaceCache(max_polygons=2, max_faces=16, ego_radius_m=1.0)
    s0 = np.zeros(2)
    wall_a = np.array([[-5.0, 1.5], [5.0, 1.5], [5.0, 2.0], [-5.0, 2.0]])       # the nearest
    wall_b = np.array([[-5.0, -3.5], [5.0, -3.5], [5.0, -3.0], [-5.0, -3.0]])
    ped = poly.regular_polygon((4.5, 0.0), 0.3, 8)                              # the farthest
    A, B, counts, c = cache([wall_a, ped, wall_b], s0, [0.0, 1.5, 0.0], np.full(3, 50.0))
    assert len(B) == 2 and sorted(c.tolist()) == [0.0, 1.5]
    for pts, speed in ((wall_a, 0.0), (wall_b, 0.0), (ped, 1.5)):
        covering = [k for k in range(len(B)) if ((A[k] @ pts.T + B[k][:, None]) <= 1e-9).all()]
        assert any(c[k] >= speed for k in covering)      # its growth is kept
        if speed == 0.0:  # a wall lies in a static hull (hard rows), not only in a moving one
            assert any(c[k] == 0.0 for k in covering)


@pytest.mark.parametrize("speed,gap,goal", [(1.4, 0.2, (8.0, 0.0)), (1.1, 0.1, (8.0, -1.0))])
def test_a_held_car_that_sped_up_is_not_held_again(speed, gap, goal):
    """Review of the hold: a pedestrian walks at a car resting just outside its 2.5 m margin.
    The hold (a static margin, no walking-speed growth) is for a car that can stop within a
    step; a held car used to stay held after it sped up (1.2-1.8 m/s) and was hit while
    moving. Now the pedestrian never reaches the car's disc (FDII's polygon is the frame's,
    10 Hz, the truth moves every step)."""
    dt, frame, r = 0.03, 0.1, 2.5
    ctrl = SafeController(MpcConfig(prebuild=False, ego_radius_m=r))
    model = double_integrator(dt)
    x = np.zeros(4)
    start = np.array([0.0, r + 0.3 + gap])
    worst = np.inf
    for k in range(200):
        t = k * dt
        tf = np.floor(t / frame + 1e-9) * frame
        seen = poly.regular_polygon(start + [0.0, -speed * tf], 0.3, 12)
        res = ctrl.step(x, [seen], np.array(goal), [True], t - tf)
        x = model.f(x, res.u)
        true_now = poly.regular_polygon(start + [0.0, -speed * (t + dt)], 0.3, 12)
        worst = min(worst, poly.segment_distance(x[:2], x[:2], true_now) - r)
    assert worst >= 0.0, worst


def jittering(ctrl, gap_m: float, jitter_m: float, steps: int = 100, seed: int = 0):
    """A car at rest ``gap_m`` outside its margin beside a standing pedestrian disc whose
    polygon moves by up to ``jitter_m`` (each axis) from one 100 ms frame to the next, as
    FDII's does; the goal is where the car stands. Returns the largest speed it reached."""
    rng = np.random.default_rng(seed)
    model = double_integrator(DT)
    r = ctrl.config.ego_radius_m
    x = np.array([0.3 + r + gap_m, 0.0, 0.0, 0.0])
    goal, vmax, frame, off = x[:2].copy(), 0.0, -1, np.zeros(2)
    for k in range(steps):
        t = k * DT
        t_frame = np.floor(t / FRAME + 1e-9) * FRAME
        if int(round(t_frame / FRAME)) != frame:
            frame, off = int(round(t_frame / FRAME)), rng.uniform(-jitter_m, jitter_m, 2)
        res = ctrl.step(x, [poly.regular_polygon(tuple(off), 0.3, 12)], goal, [True], t - t_frame)
        x = model.f(x, res.u)
        vmax = max(vmax, float(np.hypot(*x[2:4])))
    return vmax


@pytest.mark.parametrize("gap, jitter", [(0.05, 0.005), (0.05, 0.02), (0.15, 0.02), (0.22, 0.005)])
def test_a_car_at_rest_beside_a_standing_pedestrian_stays_put_through_polygon_jitter(gap, jitter):
    """Review of the creep rule: with the creep no longer taken once it cannot keep its step,
    a hold that failed on every jitter sample deeper than the shallowest one seen sent the
    car off at full effort (up to 1.7 m/s at 5 mm of jitter). The hold's band
    (MpcConfig.hold_jitter_m) keeps it stoppable: it never exceeds one step's speed change."""
    ctrl = SafeController(MpcConfig(prebuild=False, ego_radius_m=1.0))
    assert jittering(ctrl, gap, jitter) <= float(np.max(np.abs(ctrl.config.input_bounds))) + 1e-9
    no_band = SafeController(MpcConfig(prebuild=False, ego_radius_m=1.0, hold_jitter_m=0.0))
    if jitter > 0.0 and gap == 0.05:
        assert jittering(no_band, gap, jitter) > 1.0          # what the band prevents
