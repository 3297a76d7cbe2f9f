"""Baselines and the product on paper scenes (in-process), the scene figure, and the CLI."""

import json
from pathlib import Path

import pytest

from sim_harness.evaluation.baselines import METHODS
from sim_harness.evaluation.runner import evaluate_task

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper"


@pytest.fixture(scope="module")
def neo():
    return evaluate_task({"path": str(PAPER / "neo.yaml"), "methods": list(METHODS)})


@pytest.fixture(scope="module")
def pra2():
    return evaluate_task({"path": str(PAPER / "pra2.yaml"), "methods": list(METHODS)})


def _victim(d, m):
    return set(d["methods"][m]["pred"]["A"])


def test_neo_scene_classes(neo):
    assert "error" not in neo
    assert set(neo["truth"]["A"]) == {"NEO"}
    assert _victim(neo, "ours") == {"NEO"}
    assert _victim(neo, "paper") == {"NEO"}
    assert _victim(neo, "free_space") == {"NEO"}
    assert _victim(neo, "no_defence") == {"NONE"}  # trusts the fake box: phantom obstacle
    assert neo["methods"]["ours"]["frame_accuracy"] == 1.0
    for m in METHODS:
        assert neo["methods"][m]["ms_per_frame"] > 0


def test_pra2_scene_classes_and_coverage(pra2):
    assert set(pra2["truth"]["A"]) == {"PRA2"}
    assert _victim(pra2, "ours") == {"PRA2"}
    assert _victim(pra2, "paper") == {"PRA2"}
    assert _victim(pra2, "no_defence") == {"NONE"}
    # the hidden pedestrian, seen by B: inside the product's unsafe region, not in no_defence's
    assert pra2["methods"]["ours"]["coverage_min"] == pytest.approx(1.0)
    assert pra2["methods"]["no_defence"]["coverage_min"] < 1.0


def test_scene_figures_written(tmp_path):
    from services.inprocess import run_inprocess
    from sim_harness.evaluation.figures import suite_figures, write_scene_figures
    from sim_harness.evaluation.metrics import aggregate
    from sim_harness.scenario import load_scenario

    sc = load_scenario(PAPER / "pra3.yaml")
    res = run_inprocess(sc, record_path=tmp_path / "rec.jsonl")
    paths = write_scene_figures(sc, res, tmp_path / "f")
    paths += write_scene_figures(sc, tmp_path / "rec.jsonl", tmp_path / "g")  # from the run record
    assert len(paths) == 2
    for p in paths:
        assert p.suffix == ".png" and p.stat().st_size > 10_000
    a = aggregate([{"name": "x", "truth": {"A": ["NEO"]}, "collision": False,
                    "methods": {m: {"pred": {"A": ["NEO"]}, "coverage_min": 1.0, "coverage_min_self_seen": 1.0,
                                    "unsafe_area_ratio": 1.0, "ms_per_frame": 1.0, "detection_latency_frames": 0}}}
                   for m in ["ours"]], "ours")
    sp = suite_figures({"confusion": a["confusion"], "methods": {"ours": a}}, tmp_path / "s")
    assert all(p.stat().st_size > 5_000 for p in sp)


def test_cli_inprocess(tmp_path, capsys):
    from services.cli import main

    scenes = tmp_path / "scenes"
    scenes.mkdir()
    for n in ("neo", "attack_free"):
        (scenes / f"{n}.yaml").write_text((PAPER / f"{n}.yaml").read_text())
    rc = main(["eval", str(scenes), "--inprocess", "--jobs", "2", "--json", "--quiet", "--out", str(tmp_path / "o"),
               "--methods", "ours,no_defence"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    for k in ("scenes", "confusion", "tpr", "fpr", "coverage_min", "collisions", "frames"):
        assert k in s
    assert len(s["scenes"]) == 2
    assert s["tpr"]["NEO"] == 1.0 and s["fpr"] == 0.0
    assert s["confusion"]["NEO"]["NEO"] > 0
    assert (tmp_path / "o" / "summary.json").exists()
    md = (tmp_path / "o" / "report.md").read_text()
    assert "| ours |" in md and "| no_defence |" in md
