"""FdiiReport assembly and the OccupiedAreas message (proto.fdii / proto.occupied)."""

from __future__ import annotations

import numpy as np

from proto.fdii import FdiiReport, UnsafePolygon, Verdict
from proto.occupied import OccupiedArea, OccupiedAreas
from proto.scan import Pose
from services.fdii.decision import Decision
from services.perception.occupied_area import Area


def verdict_of(subject: str, index: int, d: Decision, polygon: np.ndarray, overlap_m2: float) -> Verdict:
    """Verdict with its evidence numbers: points_total/inside/outside/unknown, visible_fraction, overlap."""
    ev: dict[str, float] = {"overlap_area_m2": float(overlap_m2)}
    if d.evidence is not None:
        e = d.evidence
        ev.update(points_total=float(e.total), points_inside=float(e.inside), points_outside=float(e.outside),
                  points_unknown=float(e.unknown), visible_fraction=float(e.visible_fraction),
                  points_on_surface=float(e.on_surface))
    return Verdict(subject, index, d.verdict, d.attack_class, polygon, d.neighbours, ev)


def explained_verdict(index: int, vehicle_id: str, polygon: np.ndarray, n_points: int) -> Verdict:
    """A box on a vehicle that reports its own body: EXPLAINED (real, not checked against scans)."""
    return Verdict("box", index, "EXPLAINED", "NONE", polygon, (vehicle_id,), {"points_total": float(n_points)})


def build_report(vehicle_id: str, seq: int, stamp_ns: int, attack_class: str, verdicts: list[Verdict],
                 unsafe: list[UnsafePolygon], used: tuple[str, ...], missing: tuple[str, ...], disagreement: bool,
                 stage_ms: dict[str, float]) -> FdiiReport:
    """The proto FdiiReport of one frame."""
    return FdiiReport(vehicle_id, int(seq), int(stamp_ns), attack_class, tuple(verdicts), tuple(unsafe),
                      tuple(used), tuple(missing), bool(disagreement), {k: float(v) for k, v in stage_ms.items()})


def occupied_areas_message(vehicle_id: str, seq: int, stamp_ns: int, pose: Pose, areas: list[Area]) -> OccupiedAreas:
    """OccupiedAreas (v2v/v1/veh/{id}/occupied) from the victim's own U_Ak, U^u_A and body areas."""
    out = tuple(OccupiedArea(a.polygon_m, vehicle_id, a.tag, float(a.inflation_m)) for a in areas
                if not a.empty)
    return OccupiedAreas(vehicle_id, int(seq), int(stamp_ns), pose, out)
