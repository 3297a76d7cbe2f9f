"""A PRA that follows an obstacle: its cylinder sits on the victim's line of sight to it."""

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_harness.attacker import tracking_center
from sim_harness.engine import Simulation
from sim_harness.evaluation.runner import closed_loop_scenes
from sim_harness.scenario import AttackConfig


@settings(max_examples=200, deadline=None)
@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(0.5, 40), st.floats(-math.pi, math.pi),
       st.floats(0.2, 1.5), st.floats(0.1, 0.6), st.floats(1.0, 10.0), st.floats(10.0, 90.0), st.floats(0.0, 3.0))
def test_cylinder_between_sensor_and_target_within_the_angle(sx, sy, d, bearing, r, r_t, standoff, max_deg, body):
    a = AttackConfig("PRA", "A", (0.0, 0.0), radius=r, track="p", standoff_m=standoff, max_angle_deg=max_deg)
    tx, ty = sx + d * math.cos(bearing), sy + d * math.sin(bearing)
    c = tracking_center((sx, sy), (tx, ty), r_t, a, body)
    nearest = max(r / math.sin(math.radians(max_deg) / 2), body + r)
    if c is None:
        assert min(standoff, d - r_t - r - 0.1) < nearest
        return
    s = math.hypot(c[0] - sx, c[1] - sy)
    assert nearest - 1e-9 <= s <= standoff + 1e-9
    assert s - r >= body - 1e-9                                              # clear of the victim
    assert math.hypot(tx - c[0], ty - c[1]) >= r + r_t + 0.1 - 1e-9          # clear of the target
    # on the line of sight: the target's centre is behind the cylinder's centre
    assert abs((c[0] - sx) * (ty - sy) - (c[1] - sy) * (tx - sx)) <= 1e-6 * max(d, 1.0) * max(s, 1.0)
    assert 2 * math.degrees(math.asin(min(1.0, r / s))) <= max_deg + 1e-6


def test_followed_pedestrian_is_hidden_from_the_victim_while_the_spoofer_can_reach() -> None:
    sc = next(s for s in closed_loop_scenes(1.0) if s.name == "closed-control-pra-follow")
    # the configured centre is only the start: put it off the line of sight
    sc = dataclasses.replace(sc, attack=dataclasses.replace(sc.attack, center=(-11.6, 133.0)))
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    seen = []
    while not sim.done:
        ob = sim.observe()
        if ob.truth is not None:
            a = ob.truth.vehicles["A"]
            seen.append((a.label, a.returns_per_object.get("ped1", 0)))
        sim.step({})
    assert seen, "no LiDAR frame"
    attacked = [n for lab, n in seen if lab != "NONE"]
    assert attacked and all(n == 0 for n in attacked)
