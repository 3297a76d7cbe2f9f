"""Closed loop through the whole in-process stack (harness, FDII, MPC-DCBF), the same scene and
attacker for both methods: a pedestrian crossing the car's path at 1.4 m/s, hidden from the car
by a following PRA with a sparse return pattern (7 recorded spoofed returns per frame, fewer
than the detector boxes). ``no_defence`` (the car trusts its own detector) sees an empty road
until the spoofer can no longer fit in front of the pedestrian and only escapes it then;
``ours`` (FDII with the neighbour B, which sees the pedestrian) keeps away and reaches the goal."""

from __future__ import annotations

from sim_harness.evaluation.runner import closed_loop_scenes, evaluate_task

SCENE = "closed-control-pra-sparse-cross-1.4"


def test_the_sparse_pra_scene_is_in_the_default_closed_loop_set_and_records_only_its_budget():
    sc = {s.name: s for s in closed_loop_scenes()}[SCENE]
    assert sc.attack.kind == "PRA" and sc.attack.track == "ped1"
    assert sc.attack.spoof_points is not None and sc.attack.spoof_points < 8  # detector's min_box_points


#: a grid crossing (kerb start x = -9 m, 1.4 m/s) under the same sparse PRA
GRID_SCENE = "closed-sparse-x-9-v1.4"


def test_a_car_trusting_its_own_detector_only_escapes_the_hidden_pedestrian_ours_keeps_away():
    """Until the MPC's least-violation escape (services/control, this expectation's first
    form) the no_defence car hit the pedestrian when it reappeared 3.5 m ahead. Now it still
    sees an empty road until then and escapes by a hand's width (0.14 m in the grid run),
    while ours, whose unsafe region holds the hidden pedestrian all along (FDII with B),
    keeps more than a metre and reaches the goal (1.24 m)."""
    nd = evaluate_task({"closed": GRID_SCENE, "methods": ["no_defence"], "drive": "no_defence",
                        "crossing_grid": True})
    assert "error" not in nd, nd.get("traceback")
    assert nd["min_clearance_m"] < 0.3
    ours = evaluate_task({"closed": GRID_SCENE, "methods": ["ours"], "drive": "ours", "crossing_grid": True})
    assert "error" not in ours, ours.get("traceback")
    assert ours["collision"] is False and ours["min_clearance_m"] > 0.8
    assert ours["goal_reached"]


def test_sparse_pra_removes_the_same_beams_and_records_only_its_budget():
    import dataclasses

    import numpy as np

    from sim_harness.attacker import apply_pra
    from sim_harness.scenario import AttackConfig

    az = np.radians(np.arange(-20.0, 20.0, 0.2))
    el = np.radians(np.linspace(-30.0, 10.0, 32))
    dirs = np.stack([np.cos(el)[:, None] * np.cos(az)[None, :], np.cos(el)[:, None] * np.sin(az)[None, :],
                     np.repeat(np.sin(el)[:, None], az.size, axis=1)], axis=-1)
    ranges = np.full(dirs.shape[:2], 8.0, np.float32)
    origin = np.array([0.0, 0.0, 1.8])
    dense = AttackConfig("PRA", "A", (3.5, 0.0), radius=0.3, height=1.8)
    full = apply_pra(ranges, dirs, origin, 0.0, dense, 50.0, np.random.default_rng(0))
    sparse = apply_pra(ranges, dirs, origin, 0.0, dataclasses.replace(dense, spoof_points=7), 50.0,
                       np.random.default_rng(0))
    assert full.spoofed_mask.sum() > 50
    assert np.array_equal(full.spoofed_mask, sparse.spoofed_mask)        # every true return still lost
    assert np.isnan(sparse.ranges_m[sparse.spoofed_mask]).all()
    assert full.extra_points_m.shape[0] == full.spoofed_mask.sum() and sparse.extra_points_m.shape[0] == 7


def test_spoof_points_must_be_a_positive_integer():
    import copy

    import pytest

    from sim_harness.scenario import parse_scenario
    from sim_harness.schema import ScenarioError
    from sim_harness.evaluation.runner import REPO
    import yaml

    base = yaml.safe_load((REPO / "scenarios" / "paper" / "control.yaml").read_text())
    base.pop("expect", None)
    for bad in (0, -3, 2.5, "7"):
        d = copy.deepcopy(base)
        d["attack"] = {"kind": "PRA", "victim": "A", "center": [-11.6, 136.63], "radius": 0.8, "spoof_points": bad}
        with pytest.raises(ScenarioError, match="spoof_points"):
            parse_scenario(d, "test")
