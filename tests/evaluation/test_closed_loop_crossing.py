"""Closed loop through the whole in-process stack (harness, FDII, MPC-DCBF): a pedestrian
crossing the car's path at 1.0 m/s, kept hidden from the car by a PRA that follows it. With
the paper's static unsafe region the pedestrian walked into the front of the creeping car;
with the walking-speed bound (MpcConfig.obstacle_speed_mps) the car waits and then passes."""

from __future__ import annotations

from sim_harness.evaluation.runner import evaluate_task


def test_crossing_pedestrian_hidden_by_a_following_pra_is_never_hit():
    d = evaluate_task({"closed": "closed-control-pra-cross-1.0", "methods": ["ours"],
                       "closed_duration_s": 14.0})
    assert "error" not in d, d.get("traceback")
    assert d["collision"] is False and d["min_clearance_m"] > 0.0
    assert d["goal_reached"]
