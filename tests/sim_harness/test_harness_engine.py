"""Engine stepping: dynamics, LiDAR cadence, commands and misses, collisions, determinism."""

from __future__ import annotations

import math

import numpy as np

from proto.control import ControlCommand
from sim_harness.engine import Simulation
from sim_harness.scenario import parse_scenario
from sim_harness.world import step_bicycle, step_double_integrator
from harness_testutil import small_scene


def run(sim, cmd_fn=lambda obs: {}):
    frames = []
    while not sim.done:
        obs = sim.observe()
        if obs.lidar:
            frames.append(obs)
        sim.step(cmd_fn(obs))
    return frames


def test_dynamics_match_the_paper():
    x = step_bicycle(np.array([0.0, 0.0, 0.0]), np.array([10.0, 0.1]), 0.03, 4.0)
    assert np.allclose(x, [0.03 * 10 / 4 * math.sin(0.1), 0.3 * math.cos(0.1), 0.3 * math.sin(0.1)])
    y = step_double_integrator(np.array([1.0, 2.0, 3.0, 4.0]), np.array([1.0, -1.0]), 0.03)
    assert np.allclose(y, [1 + 0.09 + 0.0045, 2 + 0.12 - 0.0045, 4.0, 3.0])


def test_constant_speed_and_lidar_cadence():
    d = small_scene(duration_s=0.6)
    d["vehicles"][0]["speed"] = 5.0
    d["obstacles"] = []
    sim = Simulation(parse_scenario(d), np.random.default_rng(0))
    frames = run(sim)
    assert sim.tick == 20
    assert [f.tick for f in frames] == [0, 4, 7, 10, 14, 17]  # 10 Hz on a 30 ms grid
    assert [f.lidar["A"].seq for f in frames] == list(range(6))
    assert math.isclose(sim.world.vehicles["A"].xy[0], 5.0 * 0.6, rel_tol=1e-9)
    assert frames[1].lidar["A"].pose.x_m > 0  # the shared pose moved with the car
    assert frames[0].states["A"].model == "none" and frames[1].states["A"].lidar_seq == 1


def test_commands_drive_an_mpc_vehicle_and_misses_are_counted():
    d = small_scene(duration_s=0.3)
    d["vehicles"][0].update(controller="mpc", dynamics="double_integrator", goal=[10.0, 5.0])
    d["obstacles"] = []
    sim = Simulation(parse_scenario(d), np.random.default_rng(0))

    def cmds(obs):
        if obs.tick == 3:
            return {}  # every vehicle misses tick 3
        return {v: ControlCommand(v, obs.tick, obs.stamp_ns, s.model if s.model != "none" else "none",
                                  np.array([0.1, 0.0]) if s.model != "none" else np.zeros(0))
                for v, s in obs.states.items()}
    run(sim, cmds)
    st = sim.world.vehicles["A"]
    assert math.isclose(st.x[2], 0.1 * 9, rel_tol=1e-9)  # 9 of 10 commands applied
    assert sim.misses == {"A": 1, "B": 1}
    assert np.allclose(sim.observe.__self__.world.vehicles["A"].cfg.goal, (10.0, 5.0))


def test_collision_is_reported():
    d = small_scene(duration_s=1.5)
    d["vehicles"][0]["speed"] = 10.0
    sim = Simulation(parse_scenario(d), np.random.default_rng(0))
    run(sim)
    assert ("A", "ped1") in sim.collisions_seen


def test_seeded_runs_are_deterministic_and_noise_applies():
    d = small_scene(noise={"pose_position_stddev": 0.1, "pose_yaw_stddev": 0.01, "latency_ms": 100})
    d["vehicles"][0]["speed"] = 10.0
    a = run(Simulation(parse_scenario(d), np.random.default_rng(5)))
    b = run(Simulation(parse_scenario(d), np.random.default_rng(5)))
    for fa, fb in zip(a, b):
        assert np.array_equal(fa.lidar["A"].ranges_m, fb.lidar["A"].ranges_m, equal_nan=True)
        assert fa.lidar["A"].pose == fb.lidar["A"].pose
    # latency 100 ms: the shared pose of frame 1 (t = 0.12 s) is about the true pose at 0.0-0.03 s
    p = a[1].lidar["A"].pose
    assert abs(p.x_m - 0.0) < 0.7 and a[1].lidar["A"].sensor.pose_position_stddev_m == 0.1
