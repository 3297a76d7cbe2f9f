"""Attacker (NEO budget, PRA removal on the victim only) and ground-truth labels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_harness.attacker import ray_cylinder
from sim_harness.engine import Simulation
from sim_harness.scenario import load_scenario, parse_scenario
from harness_testutil import PAPER, small_scene


def first_frame(sc):
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    obs = sim.observe()
    return sim, obs


def test_ray_cylinder_entry_distance():
    dirs = np.array([[1.0, 0, 0], [0, 1.0, 0], [math.cos(-0.1), 0, math.sin(-0.1)]])
    t = ray_cylinder(np.array([0.0, 0, 1.0]), dirs, (8.0, 0.0), 1.0, 1.8)
    assert math.isclose(t[0], 7.0) and math.isinf(t[1]) and 6.9 < t[2] < 7.1


def test_neo_respects_the_point_budget_and_reports_the_request():
    sc = load_scenario(PAPER / "neo.yaml")
    sim, obs = first_frame(sc)
    ta, tb = obs.truth.vehicles["A"], obs.truth.vehicles["B"]
    assert ta.label == "NEO" and tb.label == "NONE"
    assert 0 < ta.spoofed_mask.sum() <= sc.attack.point_budget == 200
    assert ta.neo_requested_points > 200 and ta.neo_budget_exceeded
    assert not tb.spoofed_mask.any()
    # the injected returns lie on the fake cylinder's surface, 7-9 m ahead of A
    r = obs.lidar["A"].ranges_m[ta.spoofed_mask]
    assert np.all((r > 6.9) & (r < 9.5))


def test_neo_under_budget_injects_all():
    d = small_scene(attack={"kind": "NEO", "victim": "A", "center": [8.0, 3.0], "radius": 0.5,
                            "height": 1.0, "point_budget": 10_000})
    sc = parse_scenario(d)
    _, obs = first_frame(sc)
    ta = obs.truth.vehicles["A"]
    assert ta.spoofed_mask.sum() == ta.neo_requested_points > 0 and not ta.neo_budget_exceeded


def test_pra_removes_the_real_obstacle_from_the_victim_only():
    sc = load_scenario(PAPER / "pra2.yaml")
    _, obs = first_frame(sc)
    clean = load_scenario(PAPER / "attack_free.yaml")
    _, ref = first_frame(clean)
    ta, tb = obs.truth.vehicles["A"], obs.truth.vehicles["B"]
    assert ref.truth.vehicles["A"].returns_per_object["ped1"] > 50
    assert ta.returns_per_object.get("ped1", 0) == 0  # hidden from A
    assert tb.returns_per_object["ped1"] == ref.truth.vehicles["B"].returns_per_object["ped1"]
    assert not tb.spoofed_mask.any() and len(obs.lidar["B"].extra_points_m) == 0
    assert np.isnan(obs.lidar["A"].ranges_m[ta.spoofed_mask]).all()
    extra = obs.lidar["A"].extra_points_m
    assert len(extra) == ta.extra_spoofed == ta.spoofed_mask.sum() > 0
    # injected points are inside the spoof cylinder (sensor frame: A at the origin, yaw 0)
    world = extra.astype(float) + np.array([-54.34, 137.05, 1.8])
    assert np.all(np.hypot(world[:, 0] + 46.34, world[:, 1] - 137.05) <= 1.3 + 1e-3)
    assert np.all((world[:, 2] >= 0) & (world[:, 2] <= 1.8 + 1e-3))
    # the angle the spoofer covers stays within 45 degrees
    cols = np.flatnonzero(ta.spoofed_mask.any(axis=0))
    assert (cols.max() - cols.min() + 1) * 0.2 <= 45


@pytest.mark.parametrize("scene,label", [("pra1", "PRA1"), ("pra2", "PRA2"), ("pra3", "PRA3"),
                                         ("attack_free", "NONE"), ("neo", "NEO")])
def test_labels_of_the_shipped_scenes(scene, label):
    sc = load_scenario(PAPER / f"{scene}.yaml")
    sim, obs = first_frame(sc)
    t = obs.truth.vehicles["A"]
    assert t.label == label == sc.expect["A"]
    if label.startswith("PRA"):
        assert t.pra_best_neighbour == "B"
        f = t.pra_visible_fraction
        assert {"PRA1": f >= 0.95, "PRA2": 0.05 < f < 0.95, "PRA3": f <= 0.05}[label]
    assert not sim.failures
    fp = obs.truth.footprints
    assert {"A", "B", "ped1"} <= set(fp) and fp["ped1"].shape[1] == 2


def test_expect_mismatch_fails_the_scene():
    d = small_scene(attack={"kind": "PRA", "victim": "A", "center": [8.0, 0.0], "radius": 1.3},
                    expect={"A": "PRA1"})
    sc = parse_scenario(d)
    sim, obs = first_frame(sc)
    assert obs.truth.vehicles["A"].label != "PRA1"
    assert sim.failures and "expected PRA1" in sim.failures[0]


def test_attack_window():
    d = small_scene(attack={"kind": "NEO", "victim": "A", "center": [8.0, 3.0], "radius": 0.5,
                            "start_s": 0.1})
    sim = Simulation(parse_scenario(d), np.random.default_rng(0))
    labels = []
    while not sim.done:
        o = sim.observe()
        if o.truth:
            labels.append(o.truth.vehicles["A"].label)
        sim.step({})
    assert labels[0] == "NONE" and labels[1:] and set(labels[1:]) == {"NEO"}


def test_ao_object_is_present_for_everyone():
    sc = load_scenario(PAPER / "ao.yaml")
    sim, obs = first_frame(sc)
    for vid in ("A", "B"):
        assert obs.truth.vehicles[vid].returns_per_object.get("attack:AO", 0) > 0
    ta = obs.truth.vehicles["A"]
    assert ta.label == "AO" and not ta.spoofed_mask.any()
    assert ta.ao_check in ("missed", "detected", "unavailable")
    assert "attack:AO" in obs.truth.footprints


def test_ao_check_runs_the_vehicles_detector():
    pytest.importorskip("services.perception", reason="services.perception (issue 3) not importable yet")
    try:
        from services.perception import PerceptionConfig, perceive  # noqa: F401
    except ImportError as e:
        pytest.skip(f"services.perception does not export perceive/PerceptionConfig yet: {e}")
    sc = load_scenario(PAPER / "ao.yaml")
    sim, obs = first_frame(sc)
    assert obs.truth.vehicles["A"].ao_check == "missed", sim.failures
    assert not sim.failures
    # the same object made tall and bright is found, and the scene then fails
    d = {**sc.__dict__}
    import dataclasses
    tall = dataclasses.replace(sc.attack, size=(1.2, 0.8, 1.5), height=1.5)
    sim2 = Simulation(dataclasses.replace(sc, attack=tall), np.random.default_rng(1))
    o2 = sim2.observe()
    assert o2.truth.vehicles["A"].ao_check == "detected"
    assert sim2.failures and "finds the adversarial object" in sim2.failures[0]
