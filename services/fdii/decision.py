"""The decision tree of the FDII (paper Fig. 3), per box and per residual cluster, and per frame.

Per neighbour j with a view (it saw at least ``min_visible_fraction`` and
``min_evidence_points`` of the subject's points; otherwise no evidence):

- box k (Lemma 2, first part): more than ``outlier_fraction`` of the seen points outside
  U_j in j's free space -> FAKE (NEO); else REAL.
- residual cluster (second part): outside share <= outlier_fraction -> inside U_j: AO if
  j's own returns lie on the points (``surface_fraction``), else PRA3 (the area is in j's
  shadow and j has no returns there); inside share <= outlier_fraction -> PRA1 (disjoint);
  else PRA2 (partly seen).

Several neighbours: a box is FAKE/REAL if all neighbours with a view agree, else DISAGREE.
A residual cluster takes the best view (the largest seen-outside share, as the PRA1/2/3
split is defined by how much of the area an uncompromised LiDAR observes), except that a
neighbour seeing returns on the points (AO) against one seeing free space through them
(PRA1) is a contradiction: DISAGREE. No neighbour with a view: UNVERIFIED.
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


def box_outcome(ev: MatchEvidence, cfg: FdiiConfig) -> str:
    """Lemma 2, boxes: P(O^b_k) \\ U_jk non-empty (beyond the outlier share) -> FAKE, else REAL."""
    return "FAKE" if ev.outside > cfg.outlier_fraction * ev.seen else "REAL"


def residual_outcome(ev: MatchEvidence, cfg: FdiiConfig) -> str:
    """Lemma 2, residual: PRA1 / PRA2 (outside U^u_j) or PRA3 / AO (inside)."""
    if ev.outside <= cfg.outlier_fraction * ev.seen:
        return "AO" if ev.on_surface >= cfg.surface_fraction * max(ev.inside, 1) else "PRA3"
    if ev.inside <= cfg.outlier_fraction * ev.seen:
        return "PRA1"
    return "PRA2"


def decide_box(evs: list[MatchEvidence], cfg: FdiiConfig) -> Decision:
    """Verdict of one victim box over all neighbours."""
    seen = [e for e in evs if has_view(e, cfg)]
    if not seen:
        return Decision("UNVERIFIED", "UNVERIFIED", (), max(evs, key=lambda e: e.seen) if evs else None)
    outs = {e.neighbour: box_outcome(e, cfg) for e in seen}
    vals = set(outs.values())
    best = max(seen, key=lambda e: e.seen)
    if len(vals) > 1:
        return Decision("DISAGREE", "UNVERIFIED", tuple(outs), best)
    v = vals.pop()
    return Decision(v, "NEO" if v == "FAKE" else "NONE", tuple(outs), best)


def decide_residual(evs: list[MatchEvidence], cfg: FdiiConfig) -> Decision:
    """Verdict of one victim residual cluster over all neighbours (best view; AO vs PRA1 disagree)."""
    seen = [e for e in evs if has_view(e, cfg)]
    if not seen:
        return Decision("UNVERIFIED", "UNVERIFIED", (), max(evs, key=lambda e: e.seen) if evs else None)
    outs = {e.neighbour: residual_outcome(e, cfg) for e in seen}
    if "AO" in outs.values() and "PRA1" in outs.values():
        return Decision("DISAGREE", "UNVERIFIED", tuple(outs), max(seen, key=lambda e: e.seen))
    best = max(seen, key=lambda e: (e.outside / e.seen, e.seen))
    cls = outs[best.neighbour]
    verdict = "REAL" if cls == "AO" else ("HIDDEN" if cls == "PRA3" else "FAKE")
    return Decision(verdict, cls, tuple(outs), best)


def frame_class(decisions: list[Decision]) -> str:
    """Attack class of the frame: the first attack in CLASS_PRIORITY, else UNVERIFIED, else NONE."""
    classes = {d.attack_class for d in decisions}
    for c in CLASS_PRIORITY:
        if c in classes:
            return c
    return "UNVERIFIED" if "UNVERIFIED" in classes else "NONE"
