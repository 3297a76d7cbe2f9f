"""Evidence rules of the scan match and the decision tree (Lemma 2 and what goes beyond it).

- 3-D free space of a neighbour's beams (visibility.beams_pass): never claims a point on a
  surface the neighbour's beams hit, claims a point every nearby beam passed beyond;
- the detector's count prior: residual clusters below it are clutter in every branch;
- PRA3 vs AO: a neighbour's own returns on the cluster outrank another neighbour's shadow;
- PRA3 vs PRA2: seen-through points (positive evidence) make a shadowed cluster partly observed;
- map pruning with the vehicle's own pose bound (prune.map_margin);
- the harness's beam-level observability of a fake (truth.beam_visible_fraction).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import SensorModel
from proto.sim import SimMap, Wall
from services.fdii.config import FdiiConfig
from services.fdii.decision import decide_residual, residual_outcome
from services.fdii.scan_match import MatchEvidence
from services.fdii.visibility import beam_range_image, beams_pass
from services.perception.prune import map_margin, map_mask
from sim_harness.truth import beam_visible_fraction


def _sensor(channels: int = 32, columns: int = 1024, pose_sigma: float = 0.0) -> SensorModel:
    return SensorModel(np.deg2rad(np.linspace(10.0, -30.0, channels)), -math.pi, 2 * math.pi / columns, columns,
                       60.0, 0.03, pose_sigma, 0.0)


def _wall_scan(sensor: SensorModel, wall_x: float) -> np.ndarray:
    """Ranges of a sensor at the origin (height 2 m) facing a wall x = wall_x, ground elsewhere."""
    el = sensor.elevation_rad[:, None]
    az = sensor.azimuth_start_rad + np.arange(sensor.columns)[None, :] * sensor.azimuth_step_rad
    with np.errstate(divide="ignore", invalid="ignore"):
        r_ground = np.where(el < 0, 2.0 / np.sin(-el), np.inf)
        r_wall = np.where(np.cos(az) > 1e-6, wall_x / (np.cos(az) * np.cos(el)), np.inf)
    r = np.minimum(r_ground, r_wall)
    return np.where(r <= sensor.max_range_m, r, np.nan).astype(np.float32)


@settings(max_examples=60, deadline=None)
@given(st.floats(8.0, 40.0), st.floats(-0.4, 0.4), st.floats(0.25, 1.9), st.floats(0.05, 0.2))
def test_beams_never_pass_a_surface_they_hit(wall_x: float, lateral: float, z: float, tol: float) -> None:
    s = _sensor()
    full = beam_range_image(_wall_scan(s, wall_x), s)
    xyz = np.array([0.0, 0.0, 2.0])
    on_wall = np.array([[wall_x, lateral * wall_x, z]])
    assert not beams_pass(full, s, xyz, 0.0, on_wall, tol)[0]
    # halfway to the wall, high enough that no beam around it meets the ground first: every
    # beam around it returns from the wall behind it
    if z >= 0.8:
        front = np.array([[0.5 * wall_x, 0.5 * lateral * wall_x, z]])
        assert beams_pass(full, s, xyz, 0.0, front, tol)[0]


def test_no_return_and_unsent_columns_are_no_evidence() -> None:
    s = _sensor()
    r = np.full((32, 1024), np.nan, np.float32)
    full = beam_range_image(r, s)
    assert not beams_pass(full, s, np.array([0.0, 0.0, 2.0]), 0.0, np.array([[10.0, 0.0, 1.0]]), 0.1)[0]
    # only 10 columns sent, away from the point's direction
    part = beam_range_image(_wall_scan(s, 30.0)[:, :10], s, column_start=0)
    assert not beams_pass(part, s, np.array([0.0, 0.0, 2.0]), 0.0, np.array([[10.0, 0.0, 1.0]]), 0.1)[0]


def _ev(total: int, inside: int, outside: int, surf: int = 0, witness: int = 0, who: str = "B") -> MatchEvidence:
    return MatchEvidence(who, total, inside, outside, total - inside - outside, surf, witness)


def test_small_residual_clusters_are_clutter_in_every_branch() -> None:
    cfg = FdiiConfig()
    n = cfg.perception.min_box_points - 1
    for ev in (_ev(n, n, 0), _ev(n, 0, n), _ev(n, n // 2, n - n // 2), _ev(n, n, 0, surf=n)):
        assert residual_outcome(ev, cfg) == "CLUTTER"
        assert decide_residual([ev], cfg).attack_class == "NONE"
    m = cfg.perception.min_box_points
    assert residual_outcome(_ev(m, m, 0), cfg) == "PRA3"
    assert residual_outcome(_ev(m, 0, m), cfg) == "PRA1"


@settings(max_examples=80, deadline=None)
@given(st.integers(8, 400), st.data())
def test_seen_through_points_make_a_shadowed_cluster_partly_observed(total: int, data) -> None:
    """Inside-dominated cluster without j's returns on it: PRA3 only while fewer than
    min_evidence_points of its points were seen through (P(O^u) minus U_j empty up to the
    evidence count); with that many it is partly observed (PRA2), and AO evidence still wins."""
    cfg = FdiiConfig()
    k = cfg.min_evidence_points
    cap = int(cfg.outlier_fraction * total)                    # the inside branch allows this many outside
    out = data.draw(st.integers(0, cap))
    ev = _ev(total, total - out, out)
    assert residual_outcome(ev, cfg) == ("PRA2" if out >= k else "PRA3")
    assert residual_outcome(_ev(total, total - out, out, witness=k), cfg) == "AO"


def test_first_returns_in_front_are_no_ao_evidence() -> None:
    """j's first returns within the cluster's depth in front of its points (e.g. the hidden
    pedestrian behind a PRA cylinder, seen from the far side) do not make the cluster real:
    without witness returns on its footprint it stays PRA3, and it does not contradict a
    neighbour that sees free space through it (PRA1, no DISAGREE)."""
    cfg = FdiiConfig()
    in_front = _ev(200, 200, 0, surf=200, who="D")
    assert residual_outcome(in_front, cfg) == "PRA3"
    d = decide_residual([_ev(200, 0, 200, who="B"), in_front], cfg)
    assert (d.verdict, d.attack_class) == ("FAKE", "PRA1")
    on_it = _ev(200, 200, 0, surf=200, witness=cfg.min_evidence_points, who="D")
    assert decide_residual([_ev(200, 0, 200, who="B"), on_it], cfg).verdict == "DISAGREE"
    # a low object: few of j's returns above the ground threshold, but its first returns on
    # the points and one of them on the footprint: the surface j sees is the object's
    assert residual_outcome(_ev(200, 200, 0, surf=200, witness=1, who="D"), cfg) == "AO"
    assert residual_outcome(_ev(200, 200, 0, surf=50, witness=1, who="D"), cfg) == "PRA3"


@settings(max_examples=80, deadline=None)
@given(st.integers(20, 400), st.data())
def test_a_partial_view_that_sees_through_a_box_calls_it_fake(total: int, data) -> None:
    """A neighbour that saw only part of a box (below min_visible_fraction) is no evidence,
    unless its rays passed more than outlier_fraction of all the box's points: FAKE (NEO);
    a neighbour whose own returns are on the box then contradicts it (DISAGREE)."""
    from services.fdii.decision import decide_box

    cfg = FdiiConfig()
    seen_max = max(int(cfg.min_visible_fraction * total) - 1, 0)
    out = data.draw(st.integers(0, seen_max))
    ev = _ev(total, 0, out)
    fake = out >= cfg.min_evidence_points and out > cfg.outlier_fraction * total
    assert decide_box([ev], cfg).attack_class == ("NEO" if fake else "UNVERIFIED")
    if fake:
        real = _ev(total, total, 0, surf=total, who="C")
        assert decide_box([ev, real], cfg).verdict == "DISAGREE"


def test_returns_on_a_cluster_against_free_space_through_part_of_it_disagree() -> None:
    """One neighbour's own returns on the cluster (AO) against another's rays through part of
    it (PRA2): a contradiction, DISAGREE (the area stays unsafe), never FAKE."""
    cfg = FdiiConfig()
    ao = _ev(60, 60, 0, witness=40, who="B")
    part = _ev(60, 40, 20, who="C")
    assert residual_outcome(part, cfg) == "PRA2"
    d = decide_residual([ao, part], cfg)
    assert (d.verdict, d.attack_class) == ("DISAGREE", "UNVERIFIED")


def test_partial_views_contradict_both_ways() -> None:
    """A partial view through a box (FAKE) against a partial view of returns on it: DISAGREE
    (neither passes the full-view gate alone)."""
    from services.fdii.decision import decide_box

    cfg = FdiiConfig()
    through = _ev(100, 0, 20, who="B")
    on_it = _ev(100, 25, 0, surf=25, who="C")
    assert decide_box([through], cfg).verdict == "FAKE"
    assert decide_box([through, on_it], cfg).verdict == "DISAGREE"
    assert decide_box([on_it], cfg).verdict == "UNVERIFIED"          # alone it is no view


def test_a_weak_partial_view_does_not_contradict_returns_on_the_cluster() -> None:
    """A few stray seen-through points in a shadowed view (weak PRA2) against a neighbour's
    returns on the cluster: AO, as against PRA3; a clearly partial view (strong PRA2): DISAGREE."""
    cfg = FdiiConfig()
    ao = _ev(200, 200, 0, witness=5, who="B")
    weak = _ev(200, 197, 3, who="C")
    assert residual_outcome(weak, cfg) == "PRA2"
    assert decide_residual([ao, weak], cfg).attack_class == "AO"
    strong = _ev(200, 140, 60, who="D")
    assert decide_residual([ao, strong], cfg).verdict == "DISAGREE"


def test_returns_on_the_cluster_outrank_a_shadow() -> None:
    cfg = FdiiConfig()
    shadow = _ev(40, 40, 0, who="B")
    witness = _ev(40, 40, 0, witness=cfg.min_evidence_points, who="C")
    assert decide_residual([shadow], cfg).attack_class == "PRA3"
    d = decide_residual([shadow, witness], cfg)
    assert (d.attack_class, d.verdict) == ("AO", "REAL")
    # free space through the points still wins the PRA1/2 split (a PRA, not an object)
    assert decide_residual([_ev(40, 0, 40, who="D"), shadow], cfg).attack_class == "PRA1"


@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 0.3), st.floats(0.0, 0.005), st.floats(1.0, 60.0))
def test_map_margin_grows_with_the_pose_bound(sig_pos: float, sig_yaw: float, dist: float) -> None:
    s = SensorModel(np.deg2rad([0.0, -10.0]), 0.0, 0.01, 628, 80.0, 0.05, sig_pos, sig_yaw)
    p = np.array([[dist, 0.0, 1.0]])
    m = map_margin(p, np.zeros(3), s, 0.15, 3.0)[0]
    assert math.isclose(m, 0.15 + 0.05 + 3.0 * (sig_pos + sig_yaw * dist), rel_tol=1e-9)
    wall = SimMap((Wall((dist + 0.25 + m - 1e-6, -5.0), (dist + 0.25 + m - 1e-6, 5.0), 3.0, 0.5),))
    assert map_mask(p, wall, np.array([m]))[0]          # within half thickness + margin: pruned
    far = SimMap((Wall((dist + 0.25 + m + 1e-3, -5.0), (dist + 0.25 + m + 1e-3, 5.0), 3.0, 0.5),))
    assert not map_mask(p, far, np.array([m]))[0]


@settings(max_examples=30, deadline=None)
@given(st.floats(0.0, 0.6), st.integers(0, 2**31 - 1))
def test_map_mask_array_margin_equals_scalar(margin: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = np.column_stack([rng.uniform(-20, 20, 300), rng.uniform(-5, 5, 300), rng.uniform(0, 4, 300)])
    m = SimMap((Wall((-30.0, 3.0), (30.0, 3.0), 3.0, 0.5), Wall((5.0, -8.0), (5.0, -2.0), 2.0, 0.3)))
    assert np.array_equal(map_mask(pts, m, margin), map_mask(pts, m, np.full(300, margin)))


def test_beam_visibility_needs_both_bracketing_beams_and_a_return() -> None:
    s = _sensor(channels=16, columns=1024)
    ranges = _wall_scan(s, 30.0)
    scans = [(ranges, (0.0, 0.0, 2.0), 0.0, s)]
    in_front = np.array([[12.0, 0.0, 1.0], [12.0, 0.3, 0.8]])
    assert beam_visible_fraction(in_front, scans) == 1.0
    assert beam_visible_fraction(np.array([[30.0, 0.0, 1.0]]), scans) == 0.0    # on the wall
    assert beam_visible_fraction(np.array([[12.0, 0.0, 0.1]]), scans) == 0.0    # ground (<= zeta^z)
    sky = [(np.full_like(ranges, np.nan), (0.0, 0.0, 2.0), 0.0, s)]
    assert beam_visible_fraction(in_front, sky) == 0.0                           # no return: no evidence
