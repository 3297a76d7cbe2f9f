"""Metrics: coverage on known polygons, polygon distance, a hand-computed confusion matrix."""

import numpy as np
import pytest

from sim_harness.evaluation.metrics import aggregate, coverage_fraction, polygon_distance

SQ = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)


def test_coverage_known_polygons():
    assert coverage_fraction(SQ, []) == 0.0
    assert coverage_fraction(SQ, [SQ * 2 - 0.5]) == pytest.approx(1.0)
    left = np.array([[-1, -1], [0.5, -1], [0.5, 2], [-1, 2]], float)
    assert coverage_fraction(SQ, [left]) == pytest.approx(0.5)
    # two overlapping pieces: x<=0.5 and x in [0.25, 0.75] -> 0.75 (overlap counted once)
    mid = np.array([[0.25, -1], [0.75, -1], [0.75, 2], [0.25, 2]], float)
    assert coverage_fraction(SQ, [left, mid]) == pytest.approx(0.75)
    # a triangle over the lower-left half: 0.5; with the upper-right triangle: full
    tri = np.array([[0, 0], [1, 0], [0, 1]], float)
    tri2 = np.array([[1, 0], [1, 1], [0, 1]], float)
    assert coverage_fraction(SQ, [tri]) == pytest.approx(0.5)
    assert coverage_fraction(SQ, [tri, tri2]) == pytest.approx(1.0)
    far = SQ + 10
    assert coverage_fraction(SQ, [far]) == 0.0


def test_coverage_matches_a_fine_grid():
    rng = np.random.default_rng(3)
    from sim_harness.evaluation.metrics import _coverage_grid

    fp = np.array([[0, 0], [2, 0], [2.5, 1.5], [0.5, 2]], float)
    pieces = [rng.uniform(-0.5, 2.5, (5, 2)) for _ in range(4)]
    assert coverage_fraction(fp, pieces) == pytest.approx(_coverage_grid(fp, pieces, 0.005), abs=5e-3)


def test_polygon_distance():
    assert polygon_distance(SQ, SQ + [3, 0]) == pytest.approx(2.0)
    assert polygon_distance(SQ, SQ + [0.5, 0.5]) == 0.0
    assert polygon_distance(SQ, SQ + [2, 2]) == pytest.approx(np.sqrt(2))


def _scene(truth, pred, method="ours", **m):
    return {"name": "s", "truth": truth, "collision": m.pop("collision", False),
            "methods": {method: {"pred": pred, "coverage_min": m.get("coverage_min"), "coverage_min_self_seen": None,
                                 "unsafe_area_ratio": None, "ms_per_frame": 10.0, "detection_latency_frames": 0}}}


def test_hand_computed_confusion():
    scenes = [
        _scene({"A": ["NEO", "NEO", "NEO"], "B": ["NONE", "NONE", "NONE"]},
               {"A": ["NEO", "NEO", "UNVERIFIED"], "B": ["NONE", "PRA1", "NONE"]}, coverage_min=1.0),
        _scene({"A": ["PRA3", "PRA3"], "B": ["NONE", "NONE"]},
               {"A": ["PRA3", "AO"], "B": ["NONE", "UNVERIFIED"]}, coverage_min=0.5, collision=True),
    ]
    a = aggregate(scenes, "ours")
    c = a["confusion"]
    assert c["NEO"]["NEO"] == 2 and c["NEO"]["UNVERIFIED"] == 1
    assert c["NONE"]["NONE"] == 3 and c["NONE"]["PRA1"] == 1 and c["NONE"]["UNVERIFIED"] == 1
    assert c["PRA3"]["PRA3"] == 1 and c["PRA3"]["AO"] == 1
    assert sum(sum(r.values()) for r in c.values()) == a["frames"] == 10
    assert a["tpr"]["NEO"] == pytest.approx(2 / 3)
    assert a["tpr"]["PRA3"] == pytest.approx(0.5)
    assert a["tpr"]["AO"] is None
    assert a["fpr"] == pytest.approx(1 / 5)  # UNVERIFIED is not an attack declaration
    assert a["unverified_rate_on_none"] == pytest.approx(1 / 5)
    assert a["coverage_min"] == 0.5 and a["collisions"] == 1


def test_paper_lump_and_free_space_vocabulary():
    s = _scene({"A": ["PRA3", "AO", "NEO"]}, {"A": ["PRA3/AO", "PRA3/AO", "NEO"]}, method="paper")
    a = aggregate([s], "paper")
    assert a["tpr"]["PRA3"] == 1.0 and a["tpr"]["AO"] == 1.0 and a["tpr"]["NEO"] == 1.0
    assert a["confusion"]["AO"]["PRA3/AO"] == 1
    s = _scene({"A": ["PRA1", "AO", "NONE"]}, {"A": ["REMOVAL", "NONE", "NEO"]}, method="free_space")
    a = aggregate([s], "free_space")
    assert a["tpr"]["PRA1"] == 1.0 and a["tpr"]["AO"] == 0.0 and a["fpr"] == 1.0
