"""Scan match (paper Lemma 2): the victim's O^b_k and O^u against a neighbour's U_j and free space."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from proto.scan import SensorModel
from services.fdii.neighbour import NeighbourData, area_bounds
from services.fdii.visibility import beams_pass, beyond_range, column_of, in_free_space, margin_for, on_first_surface
from services.perception.geometry import convex_hull, hbar, points_in_convex
from services.perception.occupied_area import Area, angular_step, point_bound


@dataclass(frozen=True)
class MatchEvidence:
    """Lemma 2 counts for one subject (box k or residual cluster) against one neighbour j.

    ``inside``: |P(O) cap U_j| (points inside j's occupied areas, within j's range for
    every pose within the bounds: visibility.beyond_range); ``outside``: |P(O) \\ U_j|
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
    witness: int = 0
    """j's own obstacle returns on the subject's footprint (within the tolerances of the hull
    of its points): j's LiDAR hit something physically there."""
    stated: MatchEvidence | None = None
    """For counts judged per relative pose (pose_hypotheses.joint_evidence): the per-point
    counts with the whole stated bound they were derived from (a contradiction of a fake
    is taken from either)."""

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
    if xy.shape[0] > _SLICE_MIN and near.size > 1:
        return _inside_any_sliced(xy, areas, tol_m, a_lo, a_hi, near)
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


#: Above this many points, inside_any tests each area only on the points near its bounding box.
_SLICE_MIN = 256


def _inside_any_sliced(xy: np.ndarray, areas: list[Area], tol_m: np.ndarray | float, a_lo: np.ndarray,
                       a_hi: np.ndarray, near: np.ndarray) -> np.ndarray:
    """inside_any, each area tested only on the points within its bounding box + a margin.

    Occupied areas are inflated with an octagon (services.perception.geometry.inflate), so
    at every vertex some edge normal is within 22.5 degrees of any direction: a point
    farther than t / cos(22.5 deg) < 1.1 t beyond the bounding box along x or y has
    hbar > t. The margin 1.1 max(t) (+ 1 um) therefore drops no point inside (same result),
    and keeps each area's test to the few points around it.
    """
    m = np.zeros(xy.shape[0], dtype=bool)
    tol = np.broadcast_to(np.asarray(tol_m, dtype=np.float64), (xy.shape[0],))
    margin = 1.1 * float(tol.max()) + 1e-6
    order = np.argsort(xy[:, 0], kind="stable")
    xs = xy[order, 0]
    starts = np.searchsorted(xs, a_lo[near, 0] - margin, side="left")
    ends = np.searchsorted(xs, a_hi[near, 0] + margin, side="right")
    for i, s0, s1 in zip(near.tolist(), starts.tolist(), ends.tolist()):
        if s1 <= s0:
            continue
        a = areas[i]
        if a.empty:
            continue
        idx = order[s0:s1]
        y = xy[idx, 1]
        idx = idx[(y >= a_lo[i, 1] - margin) & (y <= a_hi[i, 1] + margin) & ~m[idx]]
        if idx.size == 0:
            continue
        m[idx] = hbar(xy[idx], a.a_l, a.b_l) <= tol[idx]
    return m


def victim_tolerance(points_m: np.ndarray, victim_xyz: np.ndarray, victim_sensor: SensorModel,
                     k_sigma: float) -> np.ndarray:
    """Per-point bound on the victim's own error: zeta_n^A + pose term of A at each point's distance."""
    return point_bound(points_m, victim_xyz, victim_sensor, k_sigma)


def witness_returns(xy: np.ndarray, tol_m: float, nb: NeighbourData, k_sigma: float, cell_m: float) -> int:
    """How many of j's own obstacle returns lie on the subject's footprint: within
    ``tol_m`` (the victim's bound) + j's visibility margin + one clustering cell of the
    convex hull of the subject's points P(O) (both LiDARs sample the same surface only to
    within those bounds)."""
    q = nb.obstacle_xy
    if q.shape[0] == 0 or xy.shape[0] == 0:
        return 0
    d = float(np.hypot(*(xy.mean(axis=0) - nb.sensor_xyz[:2])))
    tol = float(tol_m) + float(margin_for(nb.sensor, np.array(d), k_sigma)) + cell_m
    lo, hi = xy.min(axis=0) - tol, xy.max(axis=0) + tol
    # x on every return, y on those only (the same returns, in their order)
    x = q[:, 0]
    m = x >= lo[0]
    m &= x <= hi[0]
    idx = np.flatnonzero(m)
    y = q[idx, 1]
    near = q[idx[(y >= lo[1]) & (y <= hi[1])]]
    if near.shape[0] == 0:
        return 0
    hull = _subject_hull(xy)
    if hull.shape[0] < 3:
        d_min = np.min(np.hypot(near[:, None, 0] - xy[None, :, 0], near[:, None, 1] - xy[None, :, 1]), axis=1)
        return int((d_min <= tol).sum())
    return int(points_in_convex(near, hull, tol).sum())


#: convex_hull of recent subjects' points P(O), by their bytes (see _subject_hull).
_HULLS: dict[tuple, np.ndarray] = {}


def _subject_hull(xy: np.ndarray) -> np.ndarray:
    """convex_hull(xy), remembered by the exact bytes of ``xy``: the victim's subject P(O) is
    the same for every neighbour j of a frame, and a pure function of equal input is equal."""
    key = (xy.shape, xy.dtype.str, xy.tobytes())
    hull = _HULLS.get(key)
    if hull is None:
        if len(_HULLS) >= 256:
            _HULLS.clear()
        hull = _HULLS[key] = convex_hull(xy)
    return hull


def beam_evidence(points_m: np.ndarray, nb: NeighbourData, victim_xyz: np.ndarray, victim_sensor: SensorModel,
                  k_sigma: float) -> np.ndarray:
    """visibility.beams_pass for the victim's points with scan_match's tolerance (the
    victim's bound plus j's visibility margin without its column gap: the beam window
    covers the gap). Pointwise, so all subjects' points of a frame can go in one call."""
    if points_m.shape[0] == 0 or not nb.beam_range_m.size:
        return np.zeros(points_m.shape[0], dtype=bool)
    tol = victim_tolerance(points_m, victim_xyz, victim_sensor, k_sigma)
    d_j = np.hypot(points_m[:, 0] - nb.sensor_xyz[0], points_m[:, 1] - nb.sensor_xyz[1])
    margin = margin_for(nb.sensor, d_j, k_sigma) + tol
    return beams_pass(nb.beam_range_m, nb.sensor, nb.sensor_xyz, nb.free.yaw_rad, points_m,
                      margin - d_j * nb.sensor.azimuth_step_rad)


def scan_match(points_m: np.ndarray, nb: NeighbourData, areas: list[Area], victim_xyz: np.ndarray,
               victim_sensor: SensorModel, k_sigma: float, surface_depth_m: float | None = None,
               surface_confirms: bool = False, witness_cell_m: float | None = None,
               passed: np.ndarray | None = None) -> MatchEvidence:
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
    # j's columns toward the points and their distance d_j (column_of; FreeSpace.sensor_xyz is j's)
    cols = column_of(nb.free, xy) if xy.shape[0] else None
    d_j = cols[2] if cols is not None else np.zeros(0)
    margin = margin_for(nb.sensor, d_j, k_sigma) + tol
    vis = in_free_space(nb.free, xy, margin, cols)
    # 3-D free space: every beam of j around p returned beyond it (at p's own height, also
    # beyond the ground-density reach and inside the inflation/shadow of U_j): p is no
    # surface j could have missed, whatever area it lies in (``passed``: beam_evidence, if
    # computed for several subjects at once)
    if passed is None:
        passed = beam_evidence(points_m, nb, victim_xyz, victim_sensor, k_sigma)
    surf = 0
    if surface_depth_m is not None:
        stol = margin + d_j * angular_step(nb.sensor)
        on = on_first_surface(nb.free, xy, surface_depth_m, stol, cols) & ~passed
        surf = int(on.sum())
        if surface_confirms:
            ins = ins | on
    # beyond j's range for every pose within the bounds: no view of j (visibility.beyond_range)
    ins = ins & ~passed & ~beyond_range(nb.sensor, d_j, margin)
    out = (~ins & vis) | passed
    n = int(xy.shape[0])
    wit = 0 if witness_cell_m is None else witness_returns(xy, float(tol.max()) if n else 0.0, nb, k_sigma,
                                                           witness_cell_m)
    return MatchEvidence(nb.vehicle_id, n, int(ins.sum()), int(out.sum()), n - int(ins.sum()) - int(out.sum()), surf,
                         wit)


@dataclass(frozen=True, eq=False)
class Subject:
    """One subject of the scan match (box k or a residual cluster) as scan_match takes it."""

    points_m: np.ndarray
    areas: list[Area]
    surface_depth_m: float | None = None
    surface_confirms: bool = False
    witness_cell_m: float | None = None
    passed: np.ndarray | None = None


def scan_match_many(subjects: list[Subject], nb: NeighbourData, victim_xyz: np.ndarray,
                    victim_sensor: SensorModel, k_sigma: float) -> list[MatchEvidence]:
    """[scan_match(s.points_m, nb, s.areas, ..., s.surface_depth_m, s.surface_confirms,
    s.witness_cell_m, s.passed) for s in subjects]: Lemma 2 for every subject of a frame
    against neighbour j in one pass. Every test is per point (the tolerances, j's columns,
    free space and first surface) except P(O) cap U_j, whose per-subject area lists and
    near-area prefilter (inside_any's) become one mask of the (subject, area) pairs to test;
    the counts are then summed per subject."""
    if not subjects:
        return []
    ok = all(s.areas is nb.areas or _is_sublist(s.areas, nb.areas) for s in subjects)
    if not ok or any(s.points_m.shape[0] == 0 for s in subjects):
        return [scan_match(s.points_m, nb, s.areas, victim_xyz, victim_sensor, k_sigma, s.surface_depth_m,
                           s.surface_confirms, s.witness_cell_m, s.passed) for s in subjects]
    sizes = np.array([s.points_m.shape[0] for s in subjects])
    seg = np.repeat(np.arange(len(subjects)), sizes)
    pts = np.concatenate([s.points_m for s in subjects])
    xy = pts[:, :2]
    tol = victim_tolerance(pts, victim_xyz, victim_sensor, k_sigma)
    ins = _inside_any_subjects(xy, seg, subjects, nb, tol)
    cols = column_of(nb.free, xy)
    d_j = cols[2]
    margin = margin_for(nb.sensor, d_j, k_sigma) + tol
    vis = in_free_space(nb.free, xy, margin, cols)
    passed = np.concatenate([beam_evidence(s.points_m, nb, victim_xyz, victim_sensor, k_sigma) if s.passed is None
                             else s.passed for s in subjects])
    has_depth = np.array([s.surface_depth_m is not None for s in subjects])
    on = np.zeros(pts.shape[0], dtype=bool)
    if has_depth.any():
        depth = np.array([s.surface_depth_m if s.surface_depth_m is not None else 0.0 for s in subjects])[seg]
        stol = margin + d_j * angular_step(nb.sensor)
        on = on_first_surface(nb.free, xy, depth, stol, cols) & ~passed & has_depth[seg]
        confirms = np.array([s.surface_confirms for s in subjects])[seg]
        ins = ins | (on & confirms)
    ins = ins & ~passed & ~beyond_range(nb.sensor, d_j, margin)
    out = (~ins & vis) | passed
    n_s = len(subjects)
    n_in = np.bincount(seg[ins], minlength=n_s).tolist()
    n_out = np.bincount(seg[out], minlength=n_s).tolist()
    n_on = np.bincount(seg[on], minlength=n_s).tolist()
    lo = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    res = []
    for k, s in enumerate(subjects):
        n = int(sizes[k])
        wit = 0 if s.witness_cell_m is None else witness_returns(
            xy[lo[k]:lo[k] + n], float(tol[lo[k]:lo[k] + n].max()), nb, k_sigma, s.witness_cell_m)
        res.append(MatchEvidence(nb.vehicle_id, n, n_in[k], n_out[k], n - n_in[k] - n_out[k], n_on[k], wit))
    return res


def _is_sublist(sub: list, full: list) -> bool:
    """``sub`` is ``full`` with some elements left out (by identity, order kept)."""
    it = iter(full)
    return all(any(x is y for y in it) for x in sub)


def _inside_any_subjects(xy: np.ndarray, seg: np.ndarray, subjects: list[Subject], nb: NeighbourData,
                         tol: np.ndarray) -> np.ndarray:
    """inside_any(points of s, s.areas, tol of s) for every subject s, in one pass over j's areas.

    inside_any tests subject s against the areas of s.areas whose bounding box lies within
    1 m of s's points' box; here area m is tested on the points of the subjects for which it
    is such an area (and, as in _inside_any_sliced, only on those within its bounding box
    plus 1.1 max tol: the octagon inflation leaves every point beyond that outside)."""
    areas = nb.areas
    a_lo, a_hi = nb.bounds
    pos = {id(a): i for i, a in enumerate(areas)}
    n_s = len(subjects)
    starts = np.concatenate(([0], np.flatnonzero(np.diff(seg)) + 1))   # first point of each subject
    s_lo = np.minimum.reduceat(xy, starts, axis=0)
    s_hi = np.maximum.reduceat(xy, starts, axis=0)
    allowed = np.zeros((n_s, len(areas)), dtype=bool)
    for k, s in enumerate(subjects):
        if s.areas is areas:
            allowed[k] = True
        else:
            allowed[k, [pos[id(a)] for a in s.areas]] = True
    near = allowed & ~((a_lo[None, :, :] > s_hi[:, None, :] + 1.0).any(axis=2)
                       | (a_hi[None, :, :] < s_lo[:, None, :] - 1.0).any(axis=2))
    m = np.zeros(xy.shape[0], dtype=bool)
    margin = 1.1 * float(tol.max()) + 1e-6
    order = np.argsort(xy[:, 0], kind="stable")
    xs = xy[order, 0]
    todo = np.nonzero(near.any(axis=0))[0]
    starts = np.searchsorted(xs, a_lo[todo, 0] - margin, side="left").tolist()
    ends = np.searchsorted(xs, a_hi[todo, 0] + margin, side="right").tolist()
    for i, s0, s1 in zip(todo.tolist(), starts, ends):
        a = areas[i]
        if a.empty:
            continue
        if s1 <= s0:
            continue
        idx = order[s0:s1]
        y = xy[idx, 1]
        idx = idx[(y >= a_lo[i, 1] - margin) & (y <= a_hi[i, 1] + margin) & ~m[idx] & near[seg[idx], i]]
        if idx.size == 0:
            continue
        m[idx] = hbar(xy[idx], a.a_l, a.b_l) <= tol[idx]
    return m
