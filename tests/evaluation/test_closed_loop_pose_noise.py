"""Closed loop under the issue's pose noise (0.2 m / 0.2 deg on the shared poses, 100 ms
latency), through the whole in-process stack: the vehicle places its own scan in its own
frame (services.node.localisation.own_frame), so its own areas are not grown by its own
pose bound around the car that must keep out of them."""

from __future__ import annotations

from sim_harness.evaluation.runner import evaluate_task


def test_under_pose_noise_the_car_passes_the_hidden_crossing_pedestrian_and_reaches_its_goal():
    """The crossing pedestrian (kerb x = -8 m, 1.0 m/s) hidden from A by a following PRA. With
    A's own scan placed at the noisy shared pose, every area of A's own was grown by A's own
    3-sigma bound (0.6 m): the spoofer's cylinder, half a metre ahead of A's bumper, cut with
    B's area of A's body (grown by both cars' bounds) left a "verified" piece on A's front
    corner inside its safety disc, which moved with A: A fled backwards from it for the whole
    14 s. In its own frame A passes the pedestrian and reaches the goal (about 8.2 s)."""
    d = evaluate_task({"closed": "closed-control-pra-cross-1.0", "methods": ["ours"], "noise": "pose0.2_lat100",
                       "closed_duration_s": 10.0})
    assert "error" not in d, d.get("traceback")
    assert d["collision"] is False and d["min_clearance_m"] > 0.3
    assert d["goal_reached"], d["time_to_goal_s"]
    # Theorem 1 in the true world: every real obstacle a neighbour saw is in A's unsafe region
    m = d["methods"]["ours"]
    assert m["coverage_min"] == 1.0 and not m["coverage_misses"], m["coverage_misses"]
