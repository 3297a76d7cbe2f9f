"""The fault-suite rules on hand-made records (pure: no processes, no network)."""

from __future__ import annotations

from deploy.scoring import FrameVerdict, collisions, frame_verdicts, recovery_time, score
from deploy.suite import SUITE, select

import pytest


def _frames(verdicts: list[str | None], truth: str = "NEO", vid: str = "A", dt: float = 0.1):
    return [FrameVerdict(i * dt, vid, i, truth, v) for i, v in enumerate(verdicts)]


def test_pairs_truth_with_reports_by_vehicle_and_seq() -> None:
    ticks = [{"stamp_ns": 1_000_000_000 + i * 100_000_000, "collisions": [],
              "truth": {"vehicles": {"A": {"seq": i, "label": "NEO"}, "B": {"seq": i, "label": "NONE"}}}}
             for i in range(3)] + [{"stamp_ns": 5, "collisions": [["A", "ped1"]], "truth": None}]
    reports = [{"vehicle_id": "A", "seq": 1, "attack_class": "NEO"},
               {"vehicle_id": "B", "seq": 2, "attack_class": "NONE"}]
    fv = frame_verdicts(ticks, reports, 1_000_000_000)
    assert [(f.t_s, f.vehicle_id, f.verdict) for f in fv if f.verdict] == [(0.1, "A", "NEO"), (0.2, "B", "NONE")]
    assert collisions(ticks) == [("A", "ped1")]


def test_unverified_and_missing_are_fail_safe_but_none_under_attack_is_wrong() -> None:
    fv = _frames(["NEO", "UNVERIFIED", None, "NONE", "PRA1", "NEO"])
    s = score("x", fv, "A", (0.1, 0.45), 0, 100.0, 1000.0)
    assert (s.wrong_verdicts, s.wrong_all_clear, s.unverified_frames) == (2, 1, 2)
    assert not s.ok and any("all-clear" in p for p in s.problems)


def test_recovery_is_measured_from_the_fault_end() -> None:
    fv = _frames(["NEO"] * 5 + ["UNVERIFIED"] * 10 + ["NEO"] * 10)  # fault ends at 1.0 s
    assert recovery_time(fv, 1.0) == pytest.approx(0.5)
    s = score("x", fv, "A", (0.5, 1.0), 0, 100.0, 1000.0)
    assert s.ok and s.recovery_s == pytest.approx(0.5)
    late = _frames(["NEO"] * 5 + ["UNVERIFIED"] * 20 + ["NEO"] * 5)
    assert not score("x", late, "A", (0.5, 0.5), 0, 100.0, 1000.0).ok  # 2.0 s > 1.5 s
    assert recovery_time(_frames(["NEO", "UNVERIFIED"]), 0.0) is None


def test_collisions_memory_crashes_and_a_scene_without_attack_fail() -> None:
    fv = _frames(["NEO"] * 10)
    assert not score("x", fv, "A", (0.0, None), 1, 100.0, 1000.0).ok
    assert not score("x", fv, "A", (0.0, None), 0, 2000.0, 1000.0).ok
    assert not score("x", fv, "A", (0.0, None), 0, 100.0, 1000.0, crashes=("v exited 1",)).ok
    assert not score("x", _frames(["NONE"] * 10, truth="NONE"), "A", (0.0, None), 0, 1.0, 9.0).ok


def test_suite_catalogue() -> None:
    names = [c.name for c in select("all")]
    assert names == [c.name for c in SUITE] and len(names) == 7
    assert [c.name for c in select("loss-10pct,baseline")] == ["loss-10pct", "baseline"]
    with pytest.raises(ValueError, match="known"):
        select("nope")
    for c in SUITE:  # every window heals before the 8 s scene ends with room for recovery
        assert c.duration_s is None or c.start_s + c.duration_s + 1.5 <= 7.0


def test_unreported_tail_is_not_judged_but_a_long_silence_is_a_stall() -> None:
    lagging = _frames(["NEO"] * 20 + [None] * 10)  # reports 1 s behind when the run ends
    s = score("x", lagging, "A", (0.5, 1.0), 0, 100.0, 1000.0)
    assert s.ok and s.unreported_tail_s == pytest.approx(1.0) and s.recovery_s == 0.0
    stalled = _frames(["NEO"] * 5 + [None] * 30)
    s = score("x", stalled, "A", (0.2, 0.3), 0, 100.0, 1000.0)
    assert not s.ok and any("stopped reporting" in p for p in s.problems)
    never = _frames(["NEO"] * 5 + ["UNVERIFIED"] * 20 + [None] * 5)
    assert score("x", never, "A", (0.2, 0.5), 0, 100.0, 1000.0).recovery_s is None


def test_recovery_needs_a_settled_second_and_ignores_a_later_blip() -> None:
    fv = _frames(["UNVERIFIED"] * 5 + ["NEO"] * 12 + ["UNVERIFIED"] + ["NEO"] * 3)
    assert recovery_time(fv, 0.0) == pytest.approx(0.5)
    flappy = _frames(["UNVERIFIED", "NEO"] * 10)
    assert recovery_time(flappy, 0.0) == pytest.approx(1.9)  # only the last frame settles


def test_skipped_frames_are_neutral_but_a_silent_victim_fails() -> None:
    skipping = _frames(["UNVERIFIED"] * 5 + ["NEO", None] * 10)  # every other frame skipped
    assert recovery_time(skipping, 0.5) == pytest.approx(0.0)
    assert score("x", skipping, "A", (0.0, 0.5), 0, 1.0, 9.0).ok
    silent = _frames(["UNVERIFIED"] * 5 + [None] * 25 + ["NEO"] * 12)
    s = score("x", silent, "A", (0.0, 0.5), 0, 1.0, 9.0)
    assert any("silent for" in p for p in s.problems)


def test_fail_safe_blips_do_not_undo_a_recovery_but_wrong_verdicts_do() -> None:
    blips = _frames(["UNVERIFIED"] * 5 + (["NEO"] * 4 + ["UNVERIFIED"]) * 4)
    assert recovery_time(blips, 0.0) == pytest.approx(0.5)
    wrong = _frames(["UNVERIFIED"] * 5 + (["NEO"] * 4 + ["NONE"]) * 4)
    assert recovery_time(wrong, 0.0) is None or recovery_time(wrong, 0.0) > 1.5
