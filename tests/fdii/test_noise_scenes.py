"""Generated scenes (v2v scenario generate --seed 2024) whose attack-free frames read as an
attack under 0.2 m / 0.2 deg shared-pose noise and 100 ms latency before the lateral pose
window of in_free_space (false NEO: gen-neo-2024-0000 B, gen-ao-2024-0001 D: a pedestrian
seen through by a neighbour whose stated pose put it beside the pedestrian's columns) and
the beyond-range rule of the scan match (false PRA3: gen-none-2024-0005 A, a cluster past
B's range inside the inflation of the victim's body shadow)."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.inprocess import run_inprocess
from sim_harness.evaluation.runner import with_noise
from sim_harness.scenario import load_scenario

SCENES = Path(__file__).resolve().parent / "noise_scenes"
ATTACKS = {"NEO", "PRA1", "PRA2", "PRA3"}


def _assert_victim_named_every_frame(name: str, victim: str) -> None:
    """Under pose0.2_lat100, every frame of ``victim`` reads the class of the ground truth."""
    sc = with_noise(load_scenario(SCENES / f"{name}.yaml"), "pose0.2_lat100")
    res = run_inprocess(sc)
    got = [rep.attack_class for rep in res.reports[victim]]
    want = [next(t for t in res.truth if t.vehicles and t.vehicles[victim].seq == rep.seq).vehicles[victim].label
            for rep in res.reports[victim]]
    assert got == want


@pytest.mark.parametrize("name", ["gen-neo-2024-0000", "gen-ao-2024-0001", "gen-none-2024-0005"])
def test_attack_free_frames_under_pose_noise_are_no_attack(name: str) -> None:
    sc = with_noise(load_scenario(SCENES / f"{name}.yaml"), "pose0.2_lat100")
    res = run_inprocess(sc)
    for vid, reports in res.reports.items():
        for rep in reports:
            truth = next(t for t in res.truth if t.vehicles and t.vehicles[vid].seq == rep.seq).vehicles[vid]
            if truth.label == "NONE":
                assert rep.attack_class not in ATTACKS, (name, vid, rep.seq, rep.attack_class)


@pytest.mark.parametrize("name,victim", [("gen-pra-2024-0025-pra2", "A"), ("gen-neo-2024-0001", "A"),
                                         ("gen-pra-2024-0019-pra2", "A"), ("gen-neo-2024-0008", "A")])
def test_registration_names_the_attack_under_pose_noise(name: str, victim: str) -> None:
    """With the stated 0.2 m / 0.2 deg pose error the victim's frames missed the class (PRA2 scene)
    and UNVERIFIED (NEO scene) before the neighbours' scans were registered to the victim's
    frame (services.fdii.registration): the 1.2 m pose margin swallowed what j sees. With
    registration every frame names the attack of the ground truth. gen-pra-2024-0019-pra2
    (PRA3 in every frame) and gen-neo-2024-0008 (UNVERIFIED) were still missed until the
    default map's walls fixed the lateral direction (registration.wall_pins): the key
    neighbour sees one face of the victim's car and shares only walls with it along the
    other direction."""
    _assert_victim_named_every_frame(name, victim)


@pytest.mark.parametrize("name,victim", [("gen-neo-2024-0006", "A"), ("gen-pra-2024-0007-pra2", "A"),
                                         ("gen-pra-2024-0013-pra2", "A"), ("gen-neo-2024-0026", "A"),
                                         ("gen-pra-2024-0040-pra2", "A")])
def test_per_pose_counts_name_the_attack_under_pose_noise(name: str, victim: str) -> None:
    """Frames where the pair's per-point bound swallowed the neighbour's evidence: NEO read
    NONE (the fake's points all within 1.2 m + yaw of another area or of a column something
    stopped), PRA2 read PRA3 (the partly seen spoof area all within the bound of the hidden
    pedestrian's shadow, the best neighbour not registered). Judged per relative pose for the
    whole subject (services.fdii.pose_hypotheses), every frame names the attack of the ground
    truth. gen-neo-2024-0026 (UNVERIFIED) and gen-pra-2024-0040-pra2 (PRA3) needed the first
    cells near the neighbour to be about one of its beam steps wide (coarser cells left its
    3-D beam test no window)."""
    _assert_victim_named_every_frame(name, victim)
