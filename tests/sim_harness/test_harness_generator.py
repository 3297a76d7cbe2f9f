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
