"""Scan match (paper Lemma 2): the victim's O^b_k and O^u against a neighbour's U_j and free space."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from proto.scan import SensorModel
from services.fdii.neighbour import NeighbourData, area_bounds
from services.fdii.visibility import in_free_space, margin_for, on_first_surface
from services.perception.geometry import hbar
from services.perception.occupied_area import Area


@dataclass(frozen=True)
class MatchEvidence:
    """Lemma 2 counts for one subject (box k or residual cluster) against one neighbour j.

    ``inside``: |P(O) cap U_j| (points inside j's occupied areas); ``outside``: |P(O) \\ U_j|
    restricted to j's free space (j's rays passed there: silence is evidence);
    ``unknown``: the rest (j had no view). ``on_surface``: points where j's first return
    lies on them (AO: the object is physically there).
    """

    neighbour: str
    total: int
    inside: int
    outside: int
    unknown: int
    on_surface: int = 0

    @property
    def seen(self) -> int:
        return self.inside + self.outside

    @property
    def visible_fraction(self) -> float:
        return self.seen / self.total if self.total else 0.0


def inside_any(xy: np.ndarray, areas: list[Area], tol_m: np.ndarray | float,
               bounds: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """P(O) cap (cup_m U_jm): points inside any area (h_l(p) - tol <= 0 for all l of one area).

    ``bounds``: the areas' bounding boxes (services.fdii.neighbour.area_bounds) if known;
    areas more than 1 m off the points' bounding box are skipped (tol is far below that).
    """
    m = np.zeros(xy.shape[0], dtype=bool)
    if xy.shape[0] == 0 or not areas:
        return m
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    a_lo, a_hi = bounds if bounds is not None else area_bounds(areas)
    near = np.nonzero(~((a_lo > hi + 1.0).any(axis=1) | (a_hi < lo - 1.0).any(axis=1)))[0]
    scalar = np.isscalar(tol_m)
    for i in near.tolist():
        a = areas[i]
        if a.empty:
            continue
        idx = np.nonzero(~m)[0]
        if idx.size == 0:
            break
        t = tol_m if scalar else np.asarray(tol_m)[idx]
        m[idx] = hbar(xy[idx], a.a_l, a.b_l) <= t
    return m


def victim_tolerance(points_m: np.ndarray, victim_xyz: np.ndarray, victim_sensor: SensorModel,
                     k_sigma: float) -> np.ndarray:
    """Per-point bound on the victim's own error: zeta_n^A + pose term of A at each point's distance."""
    d = np.hypot(points_m[:, 0] - victim_xyz[0], points_m[:, 1] - victim_xyz[1])
    return victim_sensor.noise_bound_m + k_sigma * (victim_sensor.pose_position_stddev_m
                                                    + victim_sensor.pose_yaw_stddev_rad * d)


def scan_match(points_m: np.ndarray, nb: NeighbourData, areas: list[Area], victim_xyz: np.ndarray,
               victim_sensor: SensorModel, k_sigma: float, surface_depth_m: float | None = None,
               surface_confirms: bool = False) -> MatchEvidence:
    """Lemma 2 for one subject: count the victim's points in U_j, in j's free space, or unseen.

    With ``surface_depth_m``, also count the points where j's first return toward them lies
    within that depth in front of them (on j's surface: the object is physically there).
    ``surface_confirms`` (boxes) counts those points as inside too: for a box k, ``areas``
    is U_jk alone (the paper's occupied area of j's points in B_k), so a point in the
    shadow of some *other* object of j is no confirmation, only "no view".
    """
    xy = points_m[:, :2]
    tol = victim_tolerance(points_m, victim_xyz, victim_sensor, k_sigma)
    ins = inside_any(xy, areas, tol, nb.bounds if areas is nb.areas else None)
    d_j = np.hypot(xy[:, 0] - nb.sensor_xyz[0], xy[:, 1] - nb.sensor_xyz[1])
    margin = margin_for(nb.sensor, d_j, k_sigma) + tol
    vis = in_free_space(nb.free, xy, margin)
    surf = 0
    if surface_depth_m is not None:
        stol = margin + d_j * max(nb.sensor.azimuth_step_rad, nb.sensor.elevation_step_rad)
        on = on_first_surface(nb.free, xy, surface_depth_m, stol)
        surf = int(on.sum())
        if surface_confirms:
            ins = ins | on
    out = ~ins & vis
    n = int(xy.shape[0])
    return MatchEvidence(nb.vehicle_id, n, int(ins.sum()), int(out.sum()), n - int(ins.sum()) - int(out.sum()), surf)
