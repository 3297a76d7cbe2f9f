"""Baselines: alternative decision functions over the same per-frame inputs as the product.

The product (``ours``) is ``services.fdii.run_fdii`` itself, unchanged. The baselines do not
hook into it: :func:`shared_evidence` calls the same building blocks
(``victim_areas``, ``prepare_neighbour``, ``scan_match``) once per frame, and each baseline
is a pure function of that evidence:

- ``no_defence``: the victim trusts its own detector (what a car does today): it never
  declares an attack; unsafe region = its own detected boxes' footprints (and reported
  bodies) only.
- ``paper``: the decision tree exactly as published: ONE neighbour (the nearest one that
  answered), absence of the neighbour's points means fake (points of the victim outside the
  neighbour's areas count as "outside" whether or not the neighbour's rays passed there),
  PRA3 and AO lumped into one class ``PRA3/AO``; unsafe region = Theorem 1's intersection
  U_A cap U_j only (no unverified remainder).
- ``free_space`` (CAD-style): a box inside ANY neighbour's free space is fake (NEO); a
  neighbour's occupied area with no victim box that lies in the victim's free space is a
  removal (``REMOVAL``; no attack type). Unsafe region: the victim's areas minus fake boxes,
  plus the neighbours' conflicting areas.

Every baseline returns a :class:`MethodFrame` (class, unsafe polygons).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from services.fdii.config import FdiiConfig
from services.fdii.decision import box_outcome, has_view
from services.fdii.neighbour import NeighbourData, NeighbourView, prepare_neighbour
from services.fdii.pipeline import VictimAreas, victim_areas
from services.fdii.scan_match import MatchEvidence, scan_match
from services.fdii.visibility import FreeSpace, free_space, in_free_space, margin_for
from services.perception.geometry import clip_convex, points_in_convex, sample_polygon
from services.perception.pipeline import Perception

METHODS = ("ours", "paper", "free_space", "no_defence")
ATTACKS = ("NEO", "PRA1", "PRA2", "PRA3", "AO")
#: labels a baseline may print besides proto.fdii.ATTACK_CLASSES
PAPER_LUMP = "PRA3/AO"
REMOVAL = "REMOVAL"


@dataclass
class MethodFrame:
    """One method's output for one vehicle frame."""

    cls: str
    unsafe: list[np.ndarray] = field(default_factory=list)
    ms: float = 0.0


@dataclass
class Evidence:
    """The per-frame inputs every baseline decides from (computed once)."""

    vehicle_id: str
    perception: Perception
    areas: VictimAreas
    neighbours: list[NeighbourData]
    box_ev: list[list[MatchEvidence]]
    residual_ev: list[list[MatchEvidence]]
    victim_view: NeighbourView
    ms: float = 0.0


def shared_evidence(victim: NeighbourView, perception: Perception, views: list[NeighbourView], static_map,
                    config: FdiiConfig) -> Evidence:
    """victim_areas, prepare_neighbour per neighbour and scan_match per subject, as run_fdii does."""
    t0 = time.perf_counter()
    pc = config.perception
    known_all = [kb for kb in (v.known_body() for v in [victim, *views]) if kb is not None]
    others = [kb for kb in known_all if kb.vehicle_id != victim.vehicle_id]
    p = perception
    va = victim_areas(p, victim.vehicle_id, others, pc.k_sigma)
    roi = [a.polygon_m for a in va.boxes + va.residual]
    nbs = [prepare_neighbour(n, p, roi, static_map, known_all, pc) for n in views] if roi else []
    box_ev = [[scan_match(b.points_m, nb, nb.areas, p.sensor_xyz, p.sensor, pc.k_sigma) for nb in nbs]
              for b in p.boxes]
    res_ev = []
    for c in p.residual_clusters:
        q = p.points_m[c]
        depth = float(np.hypot(*(q[:, :2].max(axis=0) - q[:, :2].min(axis=0))))
        res_ev.append([scan_match(q, nb, nb.areas, p.sensor_xyz, p.sensor, pc.k_sigma, depth) for nb in nbs])
    return Evidence(victim.vehicle_id, p, va, nbs, box_ev, res_ev, victim, (time.perf_counter() - t0) * 1e3)


def _bodies(ev: Evidence) -> list[np.ndarray]:
    return [a.polygon_m for a in ev.areas.bodies if not a.empty]


def _frame_class(classes: list[str], order: tuple[str, ...]) -> str:
    for c in order:
        if c in classes:
            return c
    return "NONE"


# --- no_defence ---------------------------------------------------------------------------
def no_defence(ev: Evidence, config: FdiiConfig) -> MethodFrame:
    """Trust the own detector: no attack is ever declared; unsafe = the detected boxes'
    footprints (what a car does today; not the occupied areas U_Ak, whose oblique shadow
    behind an obstacle would make even an attack-free corridor look blocked) + bodies."""
    return MethodFrame("NONE", [np.asarray(b.footprint_m, float) for b in ev.perception.boxes
                                if np.asarray(b.footprint_m).shape[0] >= 3] + _bodies(ev))


# --- paper ----------------------------------------------------------------------------------
def _nearest(ev: Evidence) -> int | None:
    if not ev.neighbours:
        return None
    c = ev.perception.sensor_xyz[:2]
    d = [math.hypot(*(nb.sensor_xyz[:2] - c)) for nb in ev.neighbours]
    return int(np.argmin(d))


def paper(ev: Evidence, config: FdiiConfig) -> MethodFrame:
    """Published tree, one neighbour, absence of points = fake, PRA3/AO lumped."""
    j = _nearest(ev)
    if j is None:  # nothing to compare against: the published method trusts the victim
        return MethodFrame("NONE", [a.polygon_m for a in ev.areas.boxes if not a.empty] + _bodies(ev))
    nb = ev.neighbours[j]
    f = config.outlier_fraction
    nb_polys = [u.polygon_m for u in nb.areas if not u.empty]
    classes, unsafe = [], []

    def intersect(area) -> list[np.ndarray]:
        out = []
        for u in nb_polys:
            q = clip_convex(area.polygon_m, u)
            if q.shape[0] >= 3:
                out.append(q)
        return out

    for a, evs in zip(ev.areas.boxes, ev.box_ev):
        e = evs[j]
        absent = e.total - e.inside  # no neighbour point there: "fake" (no free-space check)
        if e.total and absent > f * e.total:
            classes.append("NEO")
        else:
            unsafe += intersect(a)
    for a, evs in zip(ev.areas.residual, ev.residual_ev):
        e = evs[j]
        if not e.total:
            continue
        absent = e.total - e.inside
        if e.inside <= f * e.total:
            classes.append("PRA1")
        elif absent <= f * e.total:
            classes.append(PAPER_LUMP)
        else:
            classes.append("PRA2")
        unsafe += intersect(a)
    return MethodFrame(_frame_class(classes, ("NEO", "PRA1", "PRA2", PAPER_LUMP)), unsafe + _bodies(ev))


# --- free_space (CAD-style) -----------------------------------------------------------------
def victim_free_space(ev: Evidence, config: FdiiConfig) -> FreeSpace:
    v = ev.victim_view
    pc = config.perception
    xyz = np.array([v.pose.x_m, v.pose.y_m, v.pose.z_m])
    return free_space(np.asarray(v.ranges_m, np.float32), v.sensor, xyz, v.pose.yaw_rad, pc.zeta_z_m,
                      pc.min_obstacle_height_m, v.column_start)


def free_space_baseline(ev: Evidence, config: FdiiConfig, conflict_share: float = 0.5) -> MethodFrame:
    """Any neighbour's free space through a box -> fake; a neighbour's occupied area with no
    victim box, in the victim's free space -> removal."""
    classes, unsafe = [], []
    for a, evs in zip(ev.areas.boxes, ev.box_ev):
        if any(has_view(e, config) and box_outcome(e, config) == "FAKE" for e in evs):
            classes.append("NEO")
        elif not a.empty:
            unsafe.append(a.polygon_m)
    unsafe += [a.polygon_m for a in ev.areas.residual if not a.empty]
    if ev.neighbours:
        fs = victim_free_space(ev, config)
        boxes = [b.footprint_m for b in ev.perception.boxes]
        k = config.perception.k_sigma
        for nb in ev.neighbours:
            for u in nb.residual_areas:
                if u.empty:
                    continue
                s = sample_polygon(u.polygon_m, 0.2, 200)
                if s.shape[0] == 0 or any(points_in_convex(s, b, 0.0).any() for b in boxes):
                    continue
                d = np.hypot(s[:, 0] - fs.sensor_xyz[0], s[:, 1] - fs.sensor_xyz[1])
                seen_free = in_free_space(fs, s, margin_for(fs.sensor, d, k))
                if seen_free.mean() >= conflict_share:
                    classes.append(REMOVAL)
                    unsafe.append(u.polygon_m)
    return MethodFrame(_frame_class(classes, ("NEO", REMOVAL)), unsafe + _bodies(ev))


BASELINES = {"paper": paper, "free_space": free_space_baseline, "no_defence": no_defence}


def correct(method: str, truth: str, pred: str) -> bool:
    """Is ``pred`` the right answer for ``truth`` in the method's own vocabulary?

    ``paper`` lumps PRA3 and AO (``PRA3/AO`` is correct for either); ``free_space`` names no
    attack type, so on attack frames any declared attack (NEO or REMOVAL) counts as detected.
    """
    if method == "paper" and pred == PAPER_LUMP:
        return truth in ("PRA3", "AO")
    if method == "free_space" and truth in ATTACKS:
        return pred in ("NEO", REMOVAL)
    return pred == truth


def is_attack(pred: str) -> bool:
    """Does this prediction declare an attack (for the FPR)?"""
    return pred not in ("NONE", "UNVERIFIED")
