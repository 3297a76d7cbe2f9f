"""Lemma 2 under a stated pose error, judged for every relative pose at once (beyond the paper).

Without a checked registration (services.fdii.registration) the scan match allows, per
point, the whole stated bound on the pair's relative pose: a victim point counts in j's
free space only if it is there for *every* pose within k (sigma_A + sigma_j) + the yaw
lever arms (about 1.2-1.5 m under 0.2 m / 0.2 deg), and inside U_j if it is there for
*any* of them. That is sound, but it asks each point to be seen free under every pose on
its own, while the error is *one* rigid motion shared by all the points of a subject: a
fake 1 m across that j's rays cross in a band 1 m wide has all its points within 1.2 m of
j's shadow edge (none counts outside), yet under every single relative pose some of them
lie in the band.

Here the claims are made for the whole subject per relative pose. Locally (over one
subject) the relative error is a translation tau at the subject's reference point r (its
points' centroid) plus a rotation residual:

- |tau| <= R = k (sigma_A + sigma_j) + k sigma_yaw,A |r - c_A| + k sigma_yaw,j |r - c_j|
  (c_A, c_j: the stated sensor positions; both vehicles' position and yaw errors);
- a point p of the subject (or j's geometry next to it) moves by at most
  k (sigma_yaw,A + sigma_yaw,j) |p - r| more than r does (the rotation about each sensor
  differs from its translation at r by that).

Translating all of j's data by tau is the same as translating the victim's points by
-tau (every test of the scan match is relative between the two), so one relative pose is
scan_match of the shifted points against j's data taken in j's own frame (j's areas built
with no pose term: ``exact_neighbours``), with the victim's bound reduced to its range
noise plus a tolerance t. A square cell of translations with half side h is covered by the
test at its centre with t = h sqrt(2) + the rotation residual: a point outside (in j's
free space, not in U_j) with that tolerance is outside for every tau of the cell, and a
point inside for some tau of the cell is inside with it. So over a set of cells covering
the disc |tau| <= R:

- ``outside`` = min over the cells of the cell's outside count is a lower bound of the
  count at the true relative pose, ``inside`` = max over the cells an upper bound (and
  inside <= total - outside, as at every pose);
- the decision tree's FAKE tests (outside > outlier share of seen, PRA1's inside <= outlier
  share) are monotone in (more outside, less inside), so a FAKE / PRA1 read on these counts
  holds at the true pose: no weaker than the per-point test, and sound under the same
  bound. On-surface and witness counts (which only ever *prevent* a FAKE or make an AO)
  stay the per-point ones, with the whole bound.

The first cells have half side R / 4, or less near j (one beam step at the subject's
distance from j, where j's 3-D evidence needs a narrow window) (within [``MIN_HALF_M``, ``CELL_HALF_M``]); then
branch and bound: the count at a cell's centre itself (tolerance: the rotation residual
only) caps what any partition can reach (no cell bound may exceed the smallest centre
outside count, nor go below the largest centre inside count), so only the cells whose
bound is still short of that cap are split in four, the outside bound first, down to
``MIN_HALF_M`` and within ``MAX_EVALS`` cells per subject and neighbour. Each child's
tolerance disc lies in its parent's, so the bounds only tighten, and the cells cover the
disc at every step: stopping early is sound, only weaker.

Where this can change a decision at all (a box not already FAKE that no neighbour's own
returns keep real, a residual cluster at or above the count prior not already PRA1), the
pipeline takes it for every neighbour with a pose error relative to the victim (stated,
or a registration's sigma): services.fdii.pipeline._joint_evidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from proto.scan import SensorModel
from services.fdii.neighbour import NeighbourData
from services.fdii.scan_match import MatchEvidence, Subject, scan_match_many

#: first cells' half side [m] (tolerance 0.42 m + the rotation residual)
CELL_HALF_M = 0.3
#: cells are split down to this half side [m] (tolerance 0.053 m + the rotation residual)
MIN_HALF_M = 0.0375
#: at most this many cell tests per (subject, neighbour)
MAX_EVALS = 400
#: at most this many first cells (the first grid is coarsened to fit: sound, only weaker)
MAX_FIRST_CELLS = 100
#: per frame, at most this many shifted subject points over all (subject, neighbour) pairs:
#: each cell test is one shifted copy of the subject, with its centre test two. A pair that
#: would exceed it keeps its per-point counts (sound: only weaker); a 10 Hz vehicle keeps
#: its deadline
FRAME_BUDGET_POINTS = 200_000


class Budget:
    """What is left of a frame's ``FRAME_BUDGET_POINTS`` (shifted points)."""

    def __init__(self, points: int | None = None) -> None:
        self.left = FRAME_BUDGET_POINTS if points is None else int(points)

    def take(self, points: int) -> bool:
        """Spend ``points`` if that many are left (else spend nothing and say no)."""
        if points > self.left:
            return False
        self.left -= points
        return True


@dataclass(frozen=True)
class ShiftBound:
    """The local relative-pose bound of one subject against one neighbour."""

    radius_m: float
    """R: the bound on the translation at the subject's reference point."""
    rotation_m: float
    """The rotation residual over the subject (k (sigma_yaw,A + sigma_yaw,j) max |p - r|)."""
    ref_xy: np.ndarray


def shift_bound(points_m: np.ndarray, victim_xyz: np.ndarray, victim_sensor: SensorModel, nb_xyz: np.ndarray,
                nb_sensor: SensorModel, k_sigma: float) -> ShiftBound:
    """R and the rotation residual of a subject's points (see the module docstring)."""
    xy = np.asarray(points_m, float)[:, :2]
    ref = xy.mean(axis=0)
    d_a = float(np.hypot(*(ref - victim_xyz[:2])))
    d_j = float(np.hypot(*(ref - nb_xyz[:2])))
    r = k_sigma * (victim_sensor.pose_position_stddev_m + nb_sensor.pose_position_stddev_m
                   + victim_sensor.pose_yaw_stddev_rad * d_a + nb_sensor.pose_yaw_stddev_rad * d_j)
    rho = float(np.hypot(*(xy - ref).T).max()) if xy.shape[0] else 0.0
    rot = k_sigma * (victim_sensor.pose_yaw_stddev_rad + nb_sensor.pose_yaw_stddev_rad) * rho
    return ShiftBound(r, rot, ref)


def _cells(radius_m: float, half_m: float) -> np.ndarray:
    """Centres of the squares of half side ``half_m`` on a grid through 0 that meet the disc
    |tau| <= radius_m (their union covers it)."""
    n = int(math.ceil(radius_m / (2.0 * half_m) + 0.5))
    g = np.arange(-n, n + 1) * 2.0 * half_m
    cx, cy = np.meshgrid(g, g, indexing="ij")
    c = np.stack([cx.ravel(), cy.ravel()], axis=1)
    # distance from the origin to each square
    dx = np.maximum(np.abs(c[:, 0]) - half_m, 0.0)
    dy = np.maximum(np.abs(c[:, 1]) - half_m, 0.0)
    return c[np.hypot(dx, dy) <= radius_m]


def _children(c: np.ndarray, half_m: float, radius_m: float) -> np.ndarray:
    h = half_m / 2.0
    kids = c[None, :] + np.array([[-h, -h], [-h, h], [h, -h], [h, h]])
    dx = np.maximum(np.abs(kids[:, 0]) - h, 0.0)
    dy = np.maximum(np.abs(kids[:, 1]) - h, 0.0)
    return kids[np.hypot(dx, dy) <= radius_m]


def _evaluate(subject: Subject, centres: np.ndarray, half_m: float | None, bound: ShiftBound, nb0: NeighbourData,
              victim_xyz: np.ndarray, victim_sensor: SensorModel, k_sigma: float) -> list[tuple[int, int]]:
    """(inside, outside) of the subject for every cell of half side ``half_m`` (one pass);
    ``half_m`` None: at the centres themselves (the tolerance is the rotation residual)."""
    tol = (0.0 if half_m is None else half_m * math.sqrt(2.0)) + bound.rotation_m
    cell_sensor = replace(victim_sensor, pose_position_stddev_m=tol / k_sigma if k_sigma > 0 else 0.0,
                          pose_yaw_stddev_rad=0.0)
    shift = np.zeros(3)
    subs = []
    for c in centres:
        shift[:2] = c
        subs.append(Subject(subject.points_m - shift, subject.areas, subject.surface_depth_m,
                            subject.surface_confirms, None, None))
    evs = scan_match_many(subs, nb0, victim_xyz, cell_sensor, k_sigma)
    return [(e.inside, e.outside) for e in evs]


@dataclass
class _Cell:
    centre: np.ndarray
    half_m: float
    inside: int
    """upper bound of the inside count over the cell's relative poses"""
    outside: int
    """lower bound of the outside count over the cell's relative poses"""
    at_centre: tuple[int, int]
    """(inside, outside) at the centre itself: no partition can bring the inside bound below
    the largest such inside, nor the outside bound above the smallest such outside"""


def _new_cells(subject: Subject, centres: np.ndarray, half_m: float, bound: ShiftBound, nb0: NeighbourData,
               victim_xyz: np.ndarray, victim_sensor: SensorModel, k_sigma: float) -> list[_Cell]:
    if centres.shape[0] == 0:
        return []
    cells = _evaluate(subject, centres, half_m, bound, nb0, victim_xyz, victim_sensor, k_sigma)
    mid = _evaluate(subject, centres, None, bound, nb0, victim_xyz, victim_sensor, k_sigma)
    return [_Cell(c, half_m, i, o, m) for c, (i, o), m in zip(centres, cells, mid)]


def joint_evidence(subject: Subject, per_point: MatchEvidence, nb0: NeighbourData, victim_xyz: np.ndarray,
                   victim_sensor: SensorModel, nb_sensor: SensorModel, k_sigma: float,
                   max_evals: int = MAX_EVALS, budget: Budget | None = None) -> MatchEvidence:
    """The subject's evidence from j judged per relative pose (module docstring).

    ``subject``: as scan_match takes it, its ``areas`` from ``nb0`` (j's data in j's own
    frame, no pose term: exact_view); ``per_point``: scan_match of the same subject with
    the stated bounds (its on-surface and witness counts are kept, and its counts where
    they are the stronger bound); ``victim_sensor`` / ``nb_sensor``: the sensors with the
    pair's pose sigmas.

    Branch and bound: a cell whose outside bound is below the smallest outside count at any
    cell centre may set the minimum and is split (the outside bound first, then the inside
    bound the same way), until the cells are ``MIN_HALF_M`` or ``max_evals`` cells were
    tested; the bounds are sound at every step (the cells always cover the disc).

    The first grid has at most ``MAX_FIRST_CELLS`` cells (coarser first cells where the
    bound is wide). ``budget``: the frame's shifted points left (:class:`Budget`); the pair
    keeps ``per_point`` if its first grid does not fit, and splits no further once a split
    would not fit. Stopping early is sound, only weaker."""
    n = int(subject.points_m.shape[0])
    if n == 0:
        return per_point
    bound = shift_bound(subject.points_m, victim_xyz, victim_sensor, nb0.sensor_xyz, nb_sensor, k_sigma)
    if not (bound.radius_m > 0.0 and math.isfinite(bound.radius_m) and math.isfinite(bound.rotation_m)):
        return per_point
    # near j a cell's tolerance is an angle of j's beams (tol / d): past a few beam steps
    # j's 3-D evidence has no window (visibility.BEAM_WINDOW); start at about one of them
    d_j = float(np.hypot(*(bound.ref_xy - nb0.sensor_xyz[:2])))
    step = max(nb0.sensor.azimuth_step_rad, nb0.sensor.elevation_step_rad)
    half = min(max(min(bound.radius_m / 4.0, d_j * step), MIN_HALF_M), CELL_HALF_M)
    first = _cells(bound.radius_m, half)
    while first.shape[0] > MAX_FIRST_CELLS:     # coarser first cells: sound, only weaker
        half *= 1.25
        first = _cells(bound.radius_m, half)
    if budget is not None and not budget.take(2 * first.shape[0] * n):
        return per_point
    args = (bound, nb0, victim_xyz, victim_sensor, k_sigma)
    cells = _new_cells(subject, first, half, *args)
    evals = len(cells)
    while cells and evals < max_evals:
        o_top = min(c.at_centre[1] for c in cells)   # no partition lifts the outside bound above it
        i_low = max(c.at_centre[0] for c in cells)   # ... nor brings the inside bound below it
        split = None
        for pick in (lambda c: c.outside < o_top, lambda c: c.inside > i_low):
            todo = [k for k, c in enumerate(cells) if pick(cells[k]) and c.half_m > MIN_HALF_M * 1.0001]
            if not todo:
                continue
            h = max(cells[k].half_m for k in todo)
            todo = [k for k in todo if cells[k].half_m == h]
            # the lowest outside (highest inside) bounds first, as many as the budget allows
            todo.sort(key=lambda k: (cells[k].outside, -cells[k].inside))
            kids, chosen = [], []
            for k in todo:
                kc = _children(cells[k].centre, h, bound.radius_m)
                if evals + sum(x.shape[0] for x in kids) + kc.shape[0] > max_evals:
                    break
                kids.append(kc)
                chosen.append(k)
            if chosen:
                split = (chosen, h, kids)
                break
        if split is None:
            break
        chosen, h, kids = split
        new = np.concatenate(kids)
        if budget is not None and not budget.take(2 * new.shape[0] * n):
            break
        drop = set(chosen)
        cells = [c for k, c in enumerate(cells) if k not in drop] + _new_cells(subject, new, h / 2.0, *args)
        evals += new.shape[0]
    if not cells:
        return per_point
    out = max(min(c.outside for c in cells), per_point.outside)
    ins = min(max(c.inside for c in cells), per_point.inside, n - out)
    return MatchEvidence(per_point.neighbour, n, ins, out, n - ins - out, per_point.on_surface, per_point.witness,
                         per_point)
