"""Generator: seeded determinism, every scene validates and plays as expected, class spread."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sim_harness import generator
from sim_harness.scenario import load_scenario

BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def pra_scenes():
    return generator.generate("PRA", 3, 7)


def test_seeded_determinism(pra_scenes):
    assert generator.generate("PRA", 3, 7) == pra_scenes
    assert generator.generate("PRA", 3, 8) != pra_scenes


def test_pra_spreads_over_the_three_classes(pra_scenes):
    assert [d["expect"]["A"] for d in pra_scenes] == ["PRA1", "PRA2", "PRA3"]


@pytest.mark.parametrize("kind,count", [("NONE", 2), ("NEO", 2), ("AO", 1)])
def test_every_kind_generates_valid_scenes(kind, count, tmp_path):
    scenes = generator.generate(kind, count, 3)
    paths = generator.write(scenes, tmp_path, 3, kind)
    for p, d in zip(paths, scenes):
        sc = load_scenario(p)
        assert 2 <= len(sc.vehicles) <= 6
        assert (sc.attack is None) == (kind == "NONE")
        assert sc.expect["A"] == kind
        assert generator.verify(d) is None


def test_variety(pra_scenes):
    more = pra_scenes + generator.generate("NEO", 3, 5)
    assert len({d["vehicles"][0]["lidar"]["range"] for d in more}) > 3
    assert len({tuple(d["vehicles"][0]["pose"]) for d in more}) == len(more)
    assert {len(d["vehicles"]) for d in more} != {2}


def test_cli_generate_and_validate(tmp_path):
    out = tmp_path / "gen"
    r = subprocess.run([str(BIN / "v2v"), "scenario", "generate", "--kind", "NEO", "--count", "2", "--seed", "1",
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    files = sorted(out.glob("*.yaml"))
    assert len(files) == 2
    r = subprocess.run([str(BIN / "v2v"), "scenario", "validate", *map(str, files)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and r.stdout.count("ok ") == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text(files[0].read_text().replace("duration_s:", "duraton_s:"))
    r = subprocess.run([str(BIN / "v2v"), "scenario", "validate", str(bad)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and str(bad) in r.stdout and "duraton_s" in r.stdout


def test_spoof_area_must_lie_in_free_space():
    """A NEO / PRA cylinder on or next to a real object is rejected (its points would be that
    object's); one clear of every footprint by FAKE_CLEARANCE_M is kept."""
    from sim_harness.geometry import rect_footprint
    from sim_harness.scenario import AttackConfig

    car = rect_footprint(10.0, 0.0, 0.0, 4.5, 1.8)           # x in [7.75, 12.25], y in [-0.9, 0.9]
    near = AttackConfig(kind="NEO", victim="A", center=(10.0, 2.2), radius=0.8, height=1.5)
    clear = AttackConfig(kind="NEO", victim="A", center=(10.0, 2.3 + generator.FAKE_CLEARANCE_M), radius=0.8,
                         height=1.5)
    assert generator.fake_area_blocked(near, {"D": car}) == "D"
    assert generator.fake_area_blocked(clear, {"D": car}) is None
    assert generator.fake_area_blocked(clear, {"D": car, "ped": rect_footprint(10.0, 3.3, 0.0, 0.5, 0.5)}) == "ped"


def test_verify_rejects_a_fake_on_a_real_car():
    """verify() redraws a NEO scene whose fake cylinder sits on another vehicle."""
    import copy

    d = copy.deepcopy(generator.generate("NEO", 1, 7)[0])
    assert generator.verify(d) is None
    other = next(v for v in d["vehicles"] if v["id"] != d["attack"]["victim"])
    d["attack"]["center"] = [other["pose"][0], other["pose"][1]]
    why = generator.verify(d)
    assert why is not None and "spoof area" in why and other["id"] in why
