"""The decision tree of the FDII (paper Fig. 3), per box and per residual cluster, and per frame.

Per neighbour j with a view (it saw at least ``min_visible_fraction`` and
``min_evidence_points`` of the subject's points; otherwise no evidence):

- box k (Lemma 2, first part): more than ``outlier_fraction`` of the seen points outside
  U_j in j's free space -> FAKE (NEO); else REAL. A neighbour with a partial view (below
  ``min_visible_fraction``) still counts when its rays passed more than ``outlier_fraction``
  of all the box's points (:func:`sees_through`).
- residual cluster (second part): outside share <= outlier_fraction -> inside U_j: AO if
  j's own obstacle returns lie on the cluster's footprint (``MatchEvidence.witness`` >=
  ``min_evidence_points``, or j's first returns lie on the points (``surface_fraction``) and
  at least one of them on the footprint itself; a first return merely somewhere in front of
  the points along j's ray is no such evidence: it may be the hidden object behind a PRA),
  else PRA3 (the area is in j's
  shadow and j has no returns there) unless j's rays still passed ``min_evidence_points``
  of them (the area is partly observed: PRA2); inside share <= outlier_fraction -> PRA1
  (disjoint); else PRA2 (partly seen).

Several neighbours: a box is FAKE if a neighbour sees free space through it and no other
neighbour sees its own returns on it (then DISAGREE; a partial view counts both ways,
:func:`sees_through` and :func:`sees_surface`), else REAL.
A residual cluster takes the best view (the largest seen-outside share, as the PRA1/2/3
split is defined by how much of the area an uncompromised LiDAR observes; between PRA3 and
AO, a neighbour whose own returns are on the cluster outranks one in whose shadow it lies), except that a
neighbour seeing returns on the points (AO) against one seeing free space through them
(PRA1, or through part of them: PRA2) is a contradiction: DISAGREE (one of them may be
lying, and a FAKE verdict would let the free-space view shrink the area of a real object).
A PRA2 from the shadow-dominated branch (a few seen-through points, the rest in j's
shadow) is too weak to contradict returns on the cluster: there AO outranks it, as it
outranks PRA3. No neighbour with a view: UNVERIFIED.
"""

from __future__ import annotations

from dataclasses import dataclass

from services.fdii.config import FdiiConfig
from services.fdii.scan_match import MatchEvidence

CLASS_PRIORITY = ("NEO", "PRA1", "PRA2", "PRA3", "AO")


@dataclass(frozen=True)
class Decision:
    """Verdict (proto.fdii.VERDICTS) and attack class of one subject, and who decided it."""

    verdict: str
    attack_class: str
    neighbours: tuple[str, ...]
    evidence: MatchEvidence | None


def has_view(ev: MatchEvidence, cfg: FdiiConfig) -> bool:
    """j gives evidence on the subject: it saw enough of its points (in U_j or in its free space)."""
    return ev.seen >= max(cfg.min_evidence_points, 1) and ev.visible_fraction >= cfg.min_visible_fraction


def sees_through(ev: MatchEvidence, cfg: FdiiConfig) -> bool:
    """j's rays passed through more than ``outlier_fraction`` of *all* the box's points (and
    at least ``min_evidence_points``): evidence of a fake even when j saw less than
    ``min_visible_fraction`` of the box (|P(O^b_k) \\ U_jk| exceeds the outlier share of the
    whole box, not only of the part j saw). A real surface stops j's rays, so a partial view
    of a real box gives no such points; the rest of the box is no evidence either way."""
    return ev.outside >= max(cfg.min_evidence_points, 1) and ev.outside > cfg.outlier_fraction * ev.total


def sees_surface(ev: MatchEvidence, cfg: FdiiConfig) -> bool:
    """The mirror of :func:`sees_through` for a partial view: j's own first returns lie on
    more than ``outlier_fraction`` of all the box's points (and at least
    ``min_evidence_points``): j sees the object there. Used only to contradict a fake."""
    return ev.on_surface >= max(cfg.min_evidence_points, 1) and ev.on_surface > cfg.outlier_fraction * ev.total


def box_outcome(ev: MatchEvidence, cfg: FdiiConfig) -> str:
    """Lemma 2, boxes: P(O^b_k) \\ U_jk non-empty (beyond the outlier share) -> FAKE; else REAL,
    ``REAL_SEEN`` when j's own first returns lie on the points (j sees the object itself),
    ``REAL`` when they are only inside j's occupied areas (e.g. in a shadow: not refuted)."""
    if ev.outside > cfg.outlier_fraction * ev.seen:
        return "FAKE"
    return "REAL_SEEN" if ev.on_surface >= cfg.surface_fraction * ev.seen else "REAL"


def residual_outcome(ev: MatchEvidence, cfg: FdiiConfig) -> str:
    """Lemma 2, residual: PRA1 / PRA2 (outside U^u_j) or PRA3 / AO (inside).

    Inside, with j's own returns on its footprint (the witness count), is a real object the
    victim's detector did not box. It is an
    adversarial object only if the detector could have boxed it by its count prior
    (``PerceptionConfig.min_box_points``, the detector's minimum points per object); fewer is clutter
    below the detector's resolution: REAL, no attack (it stays in the unsafe region).

    The same count prior applies to every branch: a PRA replaces each removed return by one
    spoofed point, so a cluster of fewer than ``min_box_points`` points cannot stand for a
    removed object the detector would have boxed; it is CLUTTER whatever j sees there."""
    if ev.total < cfg.perception.min_box_points:
        return "CLUTTER"
    if ev.outside <= cfg.outlier_fraction * ev.seen:
        if ev.witness >= cfg.min_evidence_points or (
                ev.witness >= 1 and ev.on_surface >= cfg.surface_fraction * max(ev.inside, 1)):
            return "AO"
        if ev.outside >= cfg.min_evidence_points:
            # P(O^u_A) \ U^u_j is not empty: j's rays passed part of the area (each such point
            # is positive evidence, its tolerance already covers the noise and pose bounds;
            # the outlier share guards the other side). Partly observed: PRA2, not PRA3
            return "PRA2"
        return "PRA3"
    if ev.inside <= cfg.outlier_fraction * ev.seen:
        return "PRA1"
    return "PRA2"


def decide_box(evs: list[MatchEvidence], cfg: FdiiConfig) -> Decision:
    """Verdict of one victim box over all neighbours.

    One neighbour whose rays pass through the box's points is Lemma 2's evidence of a fake
    (NEO), unless another neighbour's own returns lie on them: then they contradict each
    other (one may be lying): DISAGREE, the box stays unsafe. A neighbour that merely cannot
    refute (the points lie in its occupied area, e.g. a shadow) does not outvote one that
    sees through them.
    """
    seen = [e for e in evs if has_view(e, cfg) or sees_through(e, cfg)]
    if not seen:
        return Decision("UNVERIFIED", "UNVERIFIED", (), max(evs, key=lambda e: e.seen) if evs else None)
    outs = {e.neighbour: box_outcome(e, cfg) for e in seen}
    vals = set(outs.values())
    best = max(seen, key=lambda e: e.seen)
    # a partial view counts for a contradiction both ways: as its rays through the box may
    # call it fake (sees_through), its own returns on the box may refute that (sees_surface)
    surface = [e.neighbour for e in evs if e.neighbour not in outs and sees_surface(e, cfg)]
    # counts judged per relative pose (MatchEvidence.stated) contradict a fake also by the
    # per-point counts they came from: the surface test is never weaker than before
    seen_surface = [e.neighbour for e in evs if outs.get(e.neighbour) != "FAKE" and e.stated is not None
                    and (sees_surface(e.stated, cfg)
                         or (has_view(e.stated, cfg) and box_outcome(e.stated, cfg) == "REAL_SEEN"))]
    surface += [n for n in seen_surface if n not in surface and outs.get(n) != "REAL_SEEN"]
    if "FAKE" in vals and ("REAL_SEEN" in vals or surface):
        return Decision("DISAGREE", "UNVERIFIED", tuple(outs) + tuple(surface), best)
    if "FAKE" in vals:
        fake = tuple(n for n, v in outs.items() if v == "FAKE")
        return Decision("FAKE", "NEO", fake, max((e for e in seen if e.neighbour in fake), key=lambda e: e.outside))
    return Decision("REAL", "NONE", tuple(outs), best)


def decide_residual(evs: list[MatchEvidence], cfg: FdiiConfig) -> Decision:
    """Verdict of one victim residual cluster over all neighbours (best view; AO vs PRA1/PRA2 disagree)."""
    seen = [e for e in evs if has_view(e, cfg)]
    if not seen:
        return Decision("UNVERIFIED", "UNVERIFIED", (), max(evs, key=lambda e: e.seen) if evs else None)
    outs = {e.neighbour: residual_outcome(e, cfg) for e in seen}
    # PRA2 from the inside-dominated branch (a few seen-through points, the rest in j's
    # shadow) is weak: it does not contradict a neighbour's returns on the cluster
    shadowed = {e.neighbour for e in seen
                if outs[e.neighbour] == "PRA3" or (outs[e.neighbour] == "PRA2"
                                                    and e.outside <= cfg.outlier_fraction * e.seen)}
    strong_free = any(v == "PRA1" or (v == "PRA2" and n not in shadowed) for n, v in outs.items())
    if "AO" in outs.values() and strong_free:
        return Decision("DISAGREE", "UNVERIFIED", tuple(outs), max(seen, key=lambda e: e.seen))
    best = max(seen, key=lambda e: (e.outside / e.seen, e.seen))
    cls = outs[best.neighbour]
    if best.neighbour in shadowed and "AO" in outs.values():
        # the best view (nearly) cannot refute (the cluster lies in its shadow); another
        # neighbour's own returns are on it: the object is physically there
        best = max((e for e in seen if outs[e.neighbour] == "AO"), key=lambda e: e.seen)
        cls = "AO"
    if cls == "CLUTTER":
        return Decision("REAL", "NONE", tuple(outs), best)
    verdict = "REAL" if cls == "AO" else ("HIDDEN" if cls == "PRA3" else "FAKE")
    return Decision(verdict, cls, tuple(outs), best)


def frame_class(decisions: list[Decision]) -> str:
    """Attack class of the frame: the first attack in CLASS_PRIORITY, else UNVERIFIED, else NONE."""
    classes = {d.attack_class for d in decisions}
    for c in CLASS_PRIORITY:
        if c in classes:
            return c
    return "UNVERIFIED" if "UNVERIFIED" in classes else "NONE"
