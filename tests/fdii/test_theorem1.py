"""Theorem 1 and "no evidence removes nothing", on harness scans of randomised paper-like scenes."""

from hypothesis import given, settings, strategies as st

from services.fdii import FdiiConfig, NeighbourView, run_fdii

from .harness_scenes import covered, fdii_for, frames, scenario, view_of

ATTACKS = st.sampled_from([None, "NEO", "PRA", "AO"])


def _scene(kind, ped_x, ped_y, off_x, r):
    obstacles = [{"id": "ped1", "kind": "pedestrian", "position": [ped_x, ped_y], "radius": 0.3, "height": 1.8}]
    attack = None
    if kind in ("NEO", "PRA"):
        attack = {"kind": kind, "victim": "A", "center": [-54.34 + off_x, 137.05], "radius": r, "height": 1.8}
    elif kind == "AO":
        attack = {"kind": "AO", "victim": "A", "center": [-54.34 + off_x, 136.0], "size": [1.0, 0.8, 0.45],
                  "height": 0.45}
    over = {"obstacles": obstacles, "expect": {}}
    if attack:
        over["attack"] = attack
    return scenario("attack_free", **over)


@settings(max_examples=6, deadline=None)
@given(kind=ATTACKS, ped_x=st.floats(-44.0, -40.0), ped_y=st.floats(135.5, 138.5), off_x=st.floats(7.0, 9.0),
       r=st.floats(0.4, 1.3), seed=st.integers(0, 1000))
def test_unsafe_region_contains_real_obstacles(kind, ped_x, ped_y, off_x, r, seed):
    sc = _scene(kind, ped_x, ped_y, off_x, r)
    truth, lidar, sim = next(frames(sc, seed))
    for vid in lidar:
        rep = fdii_for(lidar, vid, sim)
        for oid, fp in truth.footprints.items():
            if oid != vid:
                assert covered(rep, fp), (kind, vid, oid, rep.attack_class)


@settings(max_examples=5, deadline=None)
@given(kind=ATTACKS, ped_x=st.floats(-44.0, -40.0), ped_y=st.floats(135.5, 138.5), off_x=st.floats(7.0, 9.0),
       r=st.floats(0.4, 1.3), seed=st.integers(0, 1000))
def test_no_evidence_removes_nothing(kind, ped_x, ped_y, off_x, r, seed):
    sc = _scene(kind, ped_x, ped_y, off_x, r)
    truth, lidar, sim = next(frames(sc, seed))
    a = lidar["A"]
    # no neighbours at all, and a neighbour whose frame carries no returns (no view)
    blind = lidar["B"]
    empty = NeighbourView("B", blind.ranges_m * float("nan"), blind.sensor, blind.pose, blind.body_pose, blind.body)
    for nbs in ([], [empty]):
        rep = run_fdii(view_of(a), nbs, FdiiConfig(), sim.sim_map, 0, 0, missing=("B",) if not nbs else ())
        subjects = [v for v in rep.verdicts if v.verdict != "EXPLAINED"]
        if subjects:
            assert rep.attack_class == "UNVERIFIED"
            assert all(v.verdict == "UNVERIFIED" for v in subjects)
        for v in subjects:  # the whole victim area stays unsafe
            assert covered(rep, v.polygon_m, 1e-6)
        for oid, fp in truth.footprints.items():
            if oid not in ("A", "B"):
                assert covered(rep, fp) or not subjects
