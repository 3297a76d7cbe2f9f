"""``v2v eval --closed-loop --noise ...`` runs the closed-loop scenes under every noise setting
(the noise methods drive the non-default ones), and the report keeps each setting apart: the
headline closed loop and the top-level ``collisions`` are the noise-free ones."""

from __future__ import annotations

import argparse

from sim_harness.evaluation.cli import add_arguments, build_tasks
from sim_harness.evaluation.report import summarize, write_report


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(list(argv))


def test_closed_loop_tasks_run_under_each_noise_setting_with_its_methods():
    tasks = build_tasks([], _args("--closed-loop", "--noise", "none,pose0.2_lat100", "--methods",
                                  "ours,paper", "--noise-methods", "ours"))
    clean = [t for t in tasks if t["noise"] == "none"]
    noisy = [t for t in tasks if t["noise"] == "pose0.2_lat100"]
    assert {t["drive"] for t in clean} == {"ours", "paper"} and {t["drive"] for t in noisy} == {"ours"}
    assert len(noisy) == len(clean) // 2 and all(t["closed"] for t in tasks)


def _scene(name: str, noise: str, collision: bool) -> dict:
    return {"name": name if noise == "none" else f"{name}+{noise}", "noise": noise, "drive": "ours",
            "closed_loop": True, "collision": collision, "min_clearance_m": 0.0 if collision else 1.0,
            "goal_reached": not collision, "time_to_goal_s": None if collision else 8.0, "phantom_stop": False,
            "collisions": [], "methods": {"ours": {"coverage_min": 1.0}}}


def test_the_report_keeps_the_noise_settings_apart(tmp_path):
    scenes = [_scene("closed-a", "none", False), _scene("closed-b", "none", False),
              _scene("closed-a", "pose0.2_lat100", True), _scene("closed-b", "pose0.2_lat100", False)]
    s = summarize(scenes, ["ours"])
    assert s["collisions"] == 0                                   # the noise-free closed loop
    assert s["closed_loop_by_method"]["ours"]["scenes"] == 2
    noisy = s["closed_loop_by_noise"]["pose0.2_lat100"]["closed_loop_by_method"]["ours"]
    assert noisy["scenes"] == 2 and noisy["collisions"] == ["closed-a+pose0.2_lat100"]
    write_report(scenes, tmp_path, ["ours"])
    md = (tmp_path / "report.md").read_text()
    assert "## closed loop (MPC)\n" in md and "## closed loop (MPC) under noise `pose0.2_lat100`" in md


def test_a_noise_only_run_keeps_its_collisions_in_the_headline_and_each_table_its_own(tmp_path):
    """Review: with --noise pose0.2_lat100 alone the closed loop's collision hid in
    closed_loop_by_noise (top-level collisions 0), and a noise table showed the noise-free
    closed loop's counts."""
    only = summarize([_scene("closed-a", "pose0.2_lat100", True)], ["ours"])
    assert only["collisions"] == 1 and only["closed_loop_by_method"]["ours"]["collisions"]
    scenes = [_scene("closed-a", "none", False), _scene("closed-a", "pose0.2_lat100", True)]
    write_report(scenes, tmp_path, ["ours"])
    s = summarize(scenes, ["ours"])
    from sim_harness.evaluation.report import table

    s["by_noise"] = {"pose0.2_lat100": s["methods"]}
    assert "1/1 closed-loop" in table(s, "pose0.2_lat100") and "0/1 closed-loop" in table(s)
