"""The lagged localisation estimate is brought to the scan stamp with the odometry
(services.node.localisation), so a 100 ms pose latency does not turn into a pose error
beyond the stated uncertainty (it made false NEO on attack-free frames)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import BodySize, Pose, SensorModel
from proto.sim import SimLidar
from services.node.localisation import own_frame, pose_at_stamp
from sim_harness.engine import Simulation
from sim_harness.evaluation.runner import with_noise
from sim_harness.generator import generate
from sim_harness.scenario import parse_scenario


def _msg(lag_ns, twist, yaw=0.3, delta=None, x=1.0, y=2.0):
    sensor = SensorModel(np.radians(np.linspace(10, -30, 4)), -math.pi, 2 * math.pi / 8, 8, 50.0, 0.06)
    return SimLidar("A", 1, 10**9, Pose(x, y, 1.8, yaw), Pose(x, y, 0.0, yaw), BodySize(4.5, 1.8, 1.5),
                    sensor, np.full((4, 8), np.nan, np.float32), pose_lag_ns=lag_ns, odom_twist=twist,
                    odom_delta=delta)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 500_000_000), st.floats(-30, 30), st.floats(-30, 30), st.floats(-2, 2))
def test_pose_is_moved_by_twist_times_lag(lag_ns, vx, vy, wz):
    m = _msg(lag_ns, (vx, vy, wz))
    out = pose_at_stamp(m)
    if lag_ns == 0:
        assert out is m
        return
    L = lag_ns * 1e-9
    for p in (out.pose, out.body_pose):
        assert math.isclose(p.x_m, 1.0 + vx * L, abs_tol=1e-9) and math.isclose(p.y_m, 2.0 + vy * L, abs_tol=1e-9)
        assert math.isclose(p.yaw_rad, 0.3 + wz * L, abs_tol=1e-12)
    assert out.pose.z_m == 1.8 and out.body_pose.z_m == 0.0 and out.pose_lag_ns == 0


def test_harness_pose_with_100ms_latency_is_at_the_stamp_after_odometry():
    """Generated street scene, 100 ms localisation latency, no pose noise: the shared pose
    lags by up to v L; brought forward it is within a few mm of the true pose."""
    sc = with_noise(parse_scenario(generate("NONE", 1, 7)[0], "gen"), "lat100")
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    worst_raw = worst = 0.0
    frames = 0
    while not sim.done:
        obs = sim.observe()
        for vid, m in obs.lidar.items():
            true = sim.world.vehicles[vid]
            tx, ty = true.xy
            fixed = pose_at_stamp(m)
            worst_raw = max(worst_raw, math.hypot(m.pose.x_m - tx, m.pose.y_m - ty))
            worst = max(worst, math.hypot(fixed.pose.x_m - tx, fixed.pose.y_m - ty),
                        abs(math.remainder(fixed.pose.yaw_rad - true.yaw_rad, math.tau)) * 10.0)
            frames += 1
        sim.step({})
    assert frames >= 4
    assert worst_raw > 0.2                      # the lag is real (vehicles drive at several m/s)
    assert worst < 0.01


def test_no_false_neo_on_an_attack_free_street_with_100ms_pose_latency():
    """gen-none-2024-0000 of the suite under 100 ms latency (no pose noise): with the lagged
    pose shared as it was, 6 of its frames read NEO (a real car 'seen through' by a
    neighbour); brought to the stamp, none does and every frame reads NONE."""
    from services.inprocess import run_inprocess

    d = generate("NONE", 1, 2024)[0]
    assert d["name"] == "gen-none-2024-0000"
    res = run_inprocess(with_noise(parse_scenario(d, "gen"), "lat100"))
    classes = [r.attack_class for reps in res.reports.values() for r in reps]
    assert len(classes) >= 8 and set(classes) == {"NONE"}, classes


@settings(max_examples=100, deadline=None)
@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi),
       st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi))
def test_the_odometry_delta_brings_any_lagged_pose_to_the_true_one(x0, y0, a0, x1, y1, a1):
    """Whatever the car did over the lag (a point-mass car's heading may swing by pi near
    rest), the lagged pose composed with the odometry's body-frame delta is the pose at the
    stamp, where the twist's first-order step is not."""
    c, s = math.cos(a0), math.sin(a0)
    delta = (c * (x1 - x0) + s * (y1 - y0), -s * (x1 - x0) + c * (y1 - y0), math.remainder(a1 - a0, math.tau))
    out = pose_at_stamp(_msg(100_000_000, (0.0, 0.0, 0.0), yaw=a0, delta=delta, x=x0, y=y0))
    for p in (out.pose, out.body_pose):
        assert math.isclose(p.x_m, x1, abs_tol=1e-9) and math.isclose(p.y_m, y1, abs_tol=1e-9)
        assert abs(math.remainder(p.yaw_rad - a1, math.tau)) < 1e-9
    assert out.pose_lag_ns == 0


def test_harness_gives_the_exact_delta_for_a_point_mass_car_that_swings():
    """The paper's control scene with A driven by bang-bang inputs, as the MPC drives it
    (its point-mass heading follows its velocity and swings near rest), under 100 ms latency:
    composed with the harness's odometry delta, A's pose is the true one at every frame; the
    twist's first-order step is off by decimetres or degrees (what made the false NEO of the
    control scene)."""
    from proto.control import ControlCommand
    from sim_harness.evaluation.runner import REPO
    import yaml

    d = yaml.safe_load((REPO / "scenarios" / "paper" / "control.yaml").read_text())
    d["duration_s"] = 3.0
    d.pop("expect", None)
    sc = with_noise(parse_scenario(d, "control"), "lat100")
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    rng = np.random.default_rng(3)
    worst = worst_twist = 0.0
    frames = 0
    while not sim.done:
        obs = sim.observe()
        m = obs.lidar.get("A")
        if m is not None:
            true = sim.world.vehicles["A"]
            tx, ty = true.xy
            for fixed, which in ((pose_at_stamp(m), "delta"),
                                 (pose_at_stamp(dataclasses.replace(m, odom_delta=None)), "twist")):
                err = max(math.hypot(fixed.pose.x_m - tx, fixed.pose.y_m - ty),
                          abs(math.remainder(fixed.pose.yaw_rad - true.yaw_rad, math.tau)) * 10.0)
                if which == "delta":
                    worst = max(worst, err)
                else:
                    worst_twist = max(worst_twist, err)
            frames += 1
        u = rng.choice([-0.3, 0.0, 0.3], size=2)
        sim.step({"A": ControlCommand("A", obs.tick, obs.stamp_ns, "double_integrator", u)})
    assert frames >= 20
    assert worst < 1e-6
    assert worst_twist > 0.1


def test_no_false_attack_in_the_control_scene_with_100ms_pose_latency():
    """The paper's control scene, closed loop (MPC), 100 ms localisation latency and no pose
    noise: with the twist alone A read NEO on 92 and its parked neighbour B on 80 of 140
    attack-free frames; with the odometry delta every frame of the first 4 s reads NONE."""
    from services.inprocess import run_inprocess
    from sim_harness.evaluation.runner import REPO
    import yaml

    d = yaml.safe_load((REPO / "scenarios" / "paper" / "control.yaml").read_text())
    d["duration_s"] = 4.0
    d.pop("expect", None)
    res = run_inprocess(with_noise(parse_scenario(d, "control"), "lat100"))
    classes = [r.attack_class for reps in res.reports.values() for r in reps]
    assert len(classes) >= 70 and set(classes) == {"NONE"}, sorted(set(classes))


@settings(max_examples=60, deadline=None)
@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-3.1, 3.1), st.floats(-2, 2), st.floats(-1, 1),
       st.floats(-0.5, 0.5), st.floats(-50, 50), st.floats(-50, 50), st.floats(-3.1, 3.1))
def test_the_own_frame_is_the_ego_pose_with_the_mounting_kept_and_no_stated_error(px, py, pyaw, fx, fy, dyaw,
                                                                                  ex, ey, eyaw):
    """own_frame: the sensor pose becomes the ego pose, the body keeps its offset from the
    sensor (forward fx, left fy, yaw dyaw in the sensor's frame), the stated pose error is 0;
    without an ego pose the frame is the same object."""
    sensor = SensorModel(np.radians(np.linspace(10, -30, 4)), -math.pi, 2 * math.pi / 8, 8, 50.0, 0.06,
                         pose_position_stddev_m=0.2, pose_yaw_stddev_rad=0.0035)
    c, s = math.cos(pyaw), math.sin(pyaw)
    body = Pose(px + c * fx - s * fy, py + s * fx + c * fy, 0.0, pyaw + dyaw)
    m = SimLidar("A", 1, 10**9, Pose(px, py, 1.8, pyaw), body, BodySize(4.5, 1.8, 1.5), sensor,
                 np.full((4, 8), np.nan, np.float32), pose_lag_ns=10**8)
    assert own_frame(m) is m
    out = own_frame(dataclasses.replace(m, ego_pose=Pose(ex, ey, 1.8, eyaw)))
    assert out.pose == Pose(ex, ey, 1.8, eyaw)
    ce, se = math.cos(eyaw), math.sin(eyaw)
    b = out.body_pose
    assert math.isclose(b.x_m, ex + ce * fx - se * fy, abs_tol=1e-9)
    assert math.isclose(b.y_m, ey + se * fx + ce * fy, abs_tol=1e-9)
    assert math.isclose(b.yaw_rad, eyaw + dyaw, abs_tol=1e-9) and b.z_m == 0.0
    assert out.sensor.pose_position_stddev_m == 0.0 and out.sensor.pose_yaw_stddev_rad == 0.0
    assert out.pose_lag_ns == 0 and out.odom_delta is None
    assert m.sensor.pose_position_stddev_m == 0.2          # what the vehicle shares keeps its stated error


def test_under_pose_noise_the_vehicle_places_its_own_scan_at_its_true_pose_and_shares_the_noisy_one():
    """Generated street scene under 0.2 m / 0.2 deg pose noise and 100 ms latency: the shared
    pose (what neighbours get) is off by the noise, the own frame is the true pose exactly,
    and the brain publishes its scan and occupied areas with the shared pose."""
    from proto.envelope import decode, encode
    from proto.occupied import OccupiedAreas
    from proto.scan import ScanFrame
    from services.node.brain import VehicleBrain, VehicleConfig

    sc = with_noise(parse_scenario(generate("NONE", 1, 7)[0], "gen"), "pose0.2_lat100")
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    vid = sc.vehicles[0].id
    brain = VehicleBrain(VehicleConfig(vid))
    brain.on_map(encode(sim.sim_map))
    off = []
    for _ in range(3):
        obs = sim.observe()
        if vid in obs.lidar:
            true = sim.world.vehicles[vid]
            lidar = brain.receive_lidar(encode(obs.lidar[vid]))
            frame = brain.perceive_frame(lidar)
            own = frame.own_lidar
            assert own.pose.x_m == true.xy[0] and own.pose.y_m == true.xy[1] and own.pose.yaw_rad == true.yaw_rad
            off.append(math.hypot(lidar.pose.x_m - true.xy[0], lidar.pose.y_m - true.xy[1]))
            assert decode(frame.occupied_bytes, OccupiedAreas).pose == lidar.pose
            from proto.keys import ScanQuery
            x, y = true.xy
            crop = brain.answer_query(ScanQuery(lidar.stamp_ns, (x + 5, y - 3, x + 15, y + 3)).to_parameters())
            for sf in (decode(frame.scan_bytes, ScanFrame), decode(crop, ScanFrame)):
                assert sf.pose == lidar.pose          # what neighbours get: the shared pose, and its
                assert sf.sensor.pose_position_stddev_m == 0.2 and sf.sensor.pose_yaw_stddev_rad > 0  # error
            assert decode(crop, ScanFrame).column_count < lidar.sensor.columns
        sim.step({})
    assert off and max(off) > 0.01                    # the shared pose really is noisy


def test_an_ego_pose_far_from_the_shared_one_is_counted_and_the_own_frame_still_used():
    """A harness that gave an ego pose 5 m from the shared pose (stated 0.2 m): counted once per
    frame, and the vehicle still perceives in the frame its controller steers by."""
    from proto.envelope import encode
    from proto.sim import SimMap
    from services.node.brain import VehicleBrain, VehicleConfig

    sensor = SensorModel(np.radians(np.linspace(10, -30, 4)), -math.pi, 2 * math.pi / 8, 8, 50.0, 0.06,
                         pose_position_stddev_m=0.2, pose_yaw_stddev_rad=0.0035)
    brain = VehicleBrain(VehicleConfig("A"))
    brain.on_map(encode(SimMap()))
    for seq, dx in ((1, 0.1), (2, 5.0)):
        m = SimLidar("A", seq, 10**9 * seq, Pose(1.0, 2.0, 1.8, 0.3), Pose(1.0, 2.0, 0.0, 0.3), BodySize(4.5, 1.8, 1.5),
                     sensor, np.full((4, 8), np.nan, np.float32), ego_pose=Pose(1.0 + dx, 2.0, 1.8, 0.3))
        frame = brain.perceive_frame(brain.receive_lidar(encode(m)))
        assert frame.own_lidar.pose.x_m == 1.0 + dx
        assert brain.counters["ego_pose_far_from_shared"] == (0 if dx < 1 else 1)
