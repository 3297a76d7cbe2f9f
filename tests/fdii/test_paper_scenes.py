"""The paper's four scenes (attack-free, NEO, PRA2, PRA3) plus PRA1 and AO, on harness scans.

Every frame's class matches the harness truth for every vehicle, and every real obstacle's
footprint (the other vehicles' bodies included) lies inside the unsafe region.
"""

import pytest

from .harness_scenes import covered, fdii_for, frames, scenario

SCENES = ["attack_free", "neo", "pra1", "pra2", "pra3", "ao"]


@pytest.mark.parametrize("name", SCENES)
def test_scene_class_and_containment(name):
    sc = scenario(name)
    for truth, lidar, sim in frames(sc, seed=1, n_frames=2):
        for vid in lidar:
            rep = fdii_for(lidar, vid, sim)
            want = truth.vehicles[vid].label
            assert rep.attack_class == want, (name, vid, rep.attack_class, want,
                                              [(v.subject, v.verdict, v.attack_class, v.evidence) for v in rep.verdicts])
            for oid, fp in truth.footprints.items():
                if oid == vid:
                    continue
                assert covered(rep, fp), (name, vid, oid)
        assert not sim.failures, sim.failures


def test_neighbour_body_is_not_fake():
    sc = scenario("attack_free")
    truth, lidar, sim = next(frames(sc, seed=3))
    rep = fdii_for(lidar, "A", sim)
    body = [v for v in rep.verdicts if v.verdict == "EXPLAINED"]
    assert body and body[0].neighbours == ("B",)
    assert all(v.verdict != "FAKE" for v in rep.verdicts)
    assert any(u.source == "own" for u in rep.unsafe_region)


def test_fake_car_without_report_is_caught():
    """A car-shaped NEO where no vehicle reports itself is still FAKE."""
    sc = scenario("neo", attack={"kind": "NEO", "victim": "A", "center": [-46.34, 137.05], "radius": 1.0,
                                  "height": 1.5, "point_budget": 200})
    truth, lidar, sim = next(frames(sc, seed=2))
    rep = fdii_for(lidar, "A", sim)
    assert rep.attack_class == "NEO"
