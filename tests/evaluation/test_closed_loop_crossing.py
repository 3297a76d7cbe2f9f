"""Closed loop through the whole in-process stack (harness, FDII, MPC-DCBF): a pedestrian
crossing the car's path at 1.0 m/s, kept hidden from the car by a PRA that follows it. With
the paper's static unsafe region the pedestrian walked into the front of the creeping car;
with the walking-speed bound (MpcConfig.obstacle_speed_mps) the car waits and then passes."""

from __future__ import annotations

import pytest

from sim_harness.evaluation.runner import evaluate_task


def test_crossing_pedestrian_hidden_by_a_following_pra_is_never_hit():
    d = evaluate_task({"closed": "closed-control-pra-cross-1.0", "methods": ["ours"],
                       "closed_duration_s": 14.0})
    assert "error" not in d, d.get("traceback")
    assert d["collision"] is False and d["min_clearance_m"] > 0.0
    assert d["goal_reached"]


def test_sparse_crossing_that_walked_into_the_car_no_longer_does():
    """Issue 9: the sparse-PRA crossing from kerb x = -8 at 0.8 m/s. With the lookahead held as
    a static margin whenever the walking-speed bound could not be kept, the car (slowed to
    0.2-0.4 m/s with the pedestrian's path 2 m ahead, inside the margin) set off at 1.5 m/s
    and the pedestrian walked into its rear flank at about 4.5 s; with the least-violation
    slack it keeps clear (about 1 m) and reaches the goal at about 7.7 s."""
    d = evaluate_task({"closed": "closed-sparse-x-8-v0.8", "methods": ["ours"], "crossing_grid": True,
                       "closed_duration_s": 9.0})
    assert "error" not in d, d.get("traceback")
    assert d["collision"] is False and d["min_clearance_m"] > 0.0
    assert d["goal_reached"]



def test_a_car_waiting_in_the_path_of_a_walking_pedestrian_escapes_in_time():
    """Issue 9: the sparse-PRA crossing from kerb x = -6 at 1.2 m/s, through the car's goal
    pose. The car waited for the pedestrian to pass at about (-7, 140.7), in its path, and
    the creep (N = 1, passive safety) was taken for 0.8 s although it could not keep even its
    one step of growth (slack up to 0.65 m): the car crept back at 0.3 m/s while the
    pedestrian closed in, set off at full effort too late and was walked into while moving.
    A creep that cannot keep its bound is no longer taken; the full plan's least violation
    backs the car out of the path (clearance 0.88 m) and it reaches the goal at about 9.8 s."""
    d = evaluate_task({"closed": "closed-sparse-x-6-v1.2", "methods": ["ours"], "crossing_grid": True,
                       "closed_duration_s": 11.0})
    assert "error" not in d, d.get("traceback")
    assert d["collision"] is False and d["min_clearance_m"] > 0.3
    assert d["goal_reached"]


@pytest.mark.xfail(strict=True, reason="known: the pedestrian at the 1.5 m/s bound touches the rear corner "
                                       "(README, closed loop; the old controller too)")
def test_the_crossing_at_the_walking_speed_bound_is_not_hit():
    """Issue 9, left open: the sparse-PRA crossing from kerb x = -7 m at 1.5 m/s. The car detours
    on the side the pedestrian walks toward, rides the walking-speed bound at 2-3 m/s, loses it
    when FDII's polygon of the pedestrian jumps between frames, and its least-violation escape
    is a hand too late: the controller's disc body model (radius 2.53 m) holds the car 2.53 m
    from the far wall, so it can only flee along it while the pedestrian walks into the rear
    corner. Strict: when it passes, this test fails and the README must change."""
    d = evaluate_task({"closed": "closed-sparse-x-7-v1.5", "methods": ["ours"], "crossing_grid": True,
                       "closed_duration_s": 6.0})
    assert "error" not in d, d.get("traceback")
    assert d["collision"] is False
