"""run_fdii(): one victim frame against its neighbours' scans -> FdiiReport (paper section 4.B)."""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from proto.fdii import FdiiReport
from proto.sim import SimMap
from services.fdii.config import FdiiConfig
from services.fdii.decision import (Decision, box_outcome, decide_box, decide_residual, frame_class, has_view,
                                   sees_surface)
from services.fdii.neighbour import NeighbourData, NeighbourView, prepare_neighbours
from services.fdii.pose_hypotheses import Budget, joint_evidence
from services.fdii.registration import Registration, register_view, stated_bounds, victim_cloud
from services.fdii.report import build_report, explained_verdict, verdict_of
from services.fdii.scan_match import Subject, beam_evidence, scan_match_many
from services.fdii.visibility import free_space
from services.fdii.unsafe_region import (Piece, area_cells_many, cell_evidence, needs_cells, regions_for_areas,
                                        reported_pieces, to_unsafe_polygons, view_polygons, beyond_disc_pieces)
from services.perception.bodies import KnownBody
from services.perception.geometry import halfplanes, subtract_convex
from services.perception.cluster import grid_components, split_labels
from services.perception.front_bound import front_of
from services.perception.occupied_area import (Area, body_area, body_shadow_area, occupied_area, occupied_areas,
                                              wall_shadow)
from services.perception.prune import wall_footprint
from services.perception.observation import observe_above
from services.perception.pipeline import Perception, PrunedScan, perceive, prune_scan
from services.perception.reuse import same_explanation


@dataclass(frozen=True, eq=False)
class VictimAreas:
    """The victim's occupied areas: U_Ak per box, U^u_A per residual cluster, and reported bodies.

    ``shadows``: per reported body the victim sees, what that body hides from the victim
    (occupied_area.body_shadow_area: the reported box with its shadow from the victim's
    sensor). The body itself is explained by its report (``bodies``), but what it hides is
    not: an obstacle behind another vehicle lies in that shadow, and only a neighbour's view
    can shrink it (Theorem 1), as for any other victim area."""

    boxes: list[Area]
    residual: list[Area]
    bodies: list[Area]
    shadows: list[Area] = ()
    clutter: list[Area] = ()
    """The occupied areas of the residual clusters too small to verify
    (``min_residual_points``): never an attack, but real returns all the same, so they stay
    in the unsafe region unless a neighbour sees free space there (no evidence never
    removes an obstacle)."""

    @property
    def all(self) -> list[Area]:
        return [*self.boxes, *self.residual, *self.bodies, *self.shadows, *self.clutter]


def victim_areas(p: Perception, vehicle_id: str, known: list[KnownBody], k_sigma: float,
                 cell_m: float = 0.4, static_map: SimMap | None = None) -> VictimAreas:
    """U_Ak = hull(P(O^b_k) cup O^p_k) + zeta_h from the victim's sensor; bodies: reported
    footprints; the shadows of the bodies and the clutter clusters (grid cell ``cell_m``,
    the perception's ``cluster_cell_m``) the same way.

    U_Ak already built by the perception from the same points (and the same sensor and
    k_sigma: absorb_fragments uses the perception's) is reused."""
    s, xyz = p.sensor, p.sensor_xyz
    todo = [i for i, b in enumerate(p.boxes)
            if (i, k_sigma) not in p.box_areas_m and b.indices.size == b.points_m.shape[0]]
    # the boxes still to build and every residual cluster U^u_A in one batch (the same areas)
    built = occupied_areas([(p.boxes[i].points_m, p.column[p.boxes[i].indices], "obstacle", i,
                             front_of(p.front_m, p.boxes[i].indices)) for i in todo]
                           + [(p.points_m[c], p.column[c], "residual", i, front_of(p.front_m, c))
                              for i, c in enumerate(p.residual_clusters)],
                           xyz, s, vehicle_id, k_sigma)
    batch = dict(zip(todo, built[:len(todo)]))
    res = built[len(todo):]
    boxes = [replace(p.box_areas_m[(i, k_sigma)], source_vehicle=vehicle_id) if (i, k_sigma) in p.box_areas_m else
             batch[i] if i in batch else occupied_area(b.points_m, xyz, s, vehicle_id, "obstacle", i, k_sigma)
             for i, b in enumerate(p.boxes)]
    bodies, shadows = _body_areas(p, vehicle_id, known, k_sigma, static_map)
    clutter = []
    if p.clutter_idx.size:
        labels, k = grid_components(p.points_m[p.clutter_idx, :2], cell_m)
        cl = [p.clutter_idx[c] for c in split_labels(labels, k)]
        clutter = occupied_areas([(p.points_m[c], p.column[c], "residual", -1 - i, front_of(p.front_m, c))
                                  for i, c in enumerate(cl)],
                                 xyz, s, vehicle_id, k_sigma)
    return VictimAreas(boxes, res, bodies, shadows, [a for a in clutter if not a.empty])


def _body_areas(p: Perception, vehicle_id: str, known: list[KnownBody], k_sigma: float,
                static_map: SimMap | None) -> tuple[list[Area], list[Area]]:
    """The reported bodies P(body) + their pose margin, and what each hides from the victim
    (body_shadow_area, minus what the default map's walls hide anyway), for the bodies the
    perception explained points by (``known`` gives where they are)."""
    s, xyz = p.sensor, p.sensor_xyz
    by_id = {kb.vehicle_id: kb for kb in known}
    bodies, shadows = [], []
    for i, b in enumerate(p.bodies):
        kb = by_id.get(b.vehicle_id)
        if kb is not None:
            margin = kb.pose_margin_m(k_sigma) + s.noise_bound_m
            bodies.append(body_area(kb.footprint_m, vehicle_id, i, margin))
            shadows.append(body_shadow_area(kb.footprint_m, kb.size.height_m, xyz, s.max_range_m, vehicle_id, i,
                                            margin, k_sigma * s.pose_position_stddev_m))
    if static_map is not None and static_map.walls and shadows:
        shadows = _off_the_walls(shadows, static_map, xyz, s.max_range_m, k_sigma * s.pose_position_stddev_m)
    return bodies, shadows


def with_bodies(va: VictimAreas, p: Perception, vehicle_id: str, known: list[KnownBody], k_sigma: float,
                static_map: SimMap | None = None) -> VictimAreas:
    """victim_areas(p, vehicle_id, known, ...) from ``va`` = victim_areas(p, ...) built with
    other bodies: the areas of the points (U_Ak, U^u_A, clutter) depend on the points only
    and are kept; the bodies' areas and shadows are built for ``known``."""
    bodies, shadows = _body_areas(p, vehicle_id, known, k_sigma, static_map)
    return replace(va, bodies=bodies, shadows=shadows)


def _off_the_walls(shadows: list[Area], static_map: SimMap, xyz: np.ndarray, max_range_m: float,
                   sensor_margin_m: float) -> list[Area]:
    """The shadows minus what the default map's walls hide anyway (wall_shadow: for every
    sensor position within the bound): the region behind a wall is no one's view and no
    area of the unsafe region, with or without a vehicle in front of it."""
    key = (float(xyz[0]), float(xyz[1]), float(xyz[2]), float(max_range_m), float(sensor_margin_m))
    walls = [_wall_shadow_at((tuple(w.start_m), tuple(w.end_m), w.height_m, w.thickness_m), key)
             for w in static_map.walls if math.hypot(w.end_m[0] - w.start_m[0], w.end_m[1] - w.start_m[1]) > 1e-9]
    out = []
    for a in shadows:
        pieces = [a.polygon_m]
        for poly, wa, wb in walls:
            pieces = [q for pc_ in pieces for q in subtract_convex(pc_, poly, (wa, wb))]
        for q in pieces:
            if q.shape[0] >= 3:
                qa, qb = halfplanes(q)
                out.append(Area(q, qa, qb, a.source_vehicle, a.tag, a.index, a.inflation_m))
    return out


@functools.lru_cache(maxsize=256)
def _wall_shadow_at(wall: tuple, at: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """wall_shadow of one default-map wall (start, end, height, thickness) from the sensor
    at (x, y, z) with (max range, pose bound): a pure function of those numbers, kept for a
    vehicle that stands still (read-only arrays)."""
    from proto.sim import Wall

    start, end, height, thickness = wall
    x, y, z, max_range_m, margin_m = at
    out = wall_shadow(wall_footprint(Wall(start, end, height, thickness)), height, np.array([x, y, z]),
                      max_range_m, margin_m)
    for arr in out:
        arr.flags.writeable = False
    return out


#: The decision for a body's shadow and a clutter cluster: real, never an attack, shrunk like
#: a REAL area; no verdict row of its own.
_UNSEEN = Decision("REAL", "NONE", (), None)


def beyond_range_pieces(nbs: list[NeighbourData], sensor_xyz: np.ndarray, max_range_m: float,
                        sides: int = 32) -> list[Piece]:
    """Theorem 1 where the victim cannot sense: beyond its range the victim has no evidence,
    so its occupied region there is everything and (cup_k U_Ak) cap U_jm is U_jm itself.
    For every area U^u_j of a neighbour (a cluster of its own returns not matched to a victim
    box, not a reported body), the part of U_jm outside the victim's range disc is kept
    (``neighbour``: seen only by a neighbour), as the exact convex pieces of U_jm minus the
    n-gon inscribed in the disc (unsafe_region.beyond_disc_pieces). The pipeline now keeps
    more (unsafe_region.reported_pieces); this is the range-disc part alone."""
    return beyond_disc_pieces([a for nb in nbs for a in nb.residual_areas if not a.empty], sensor_xyz[:2],
                              max_range_m, sides)


def _known_bodies(victim: NeighbourView, neighbours: list[NeighbourView]) -> list[KnownBody]:
    out = []
    for v in [victim, *neighbours]:
        kb = v.known_body()
        if kb is not None:
            out.append(kb)
    return out


def _subjects(p: Perception, nbs: list[NeighbourData], passed: dict, victim_body: int | None,
              pc) -> dict[str, list[Subject]]:  # noqa: ANN001
    """Per neighbour, the scan-match subjects of the frame (Lemma 2).

    Every box k first: P(O^b_k) against j's occupied areas (U_jk with its shadow, and j's
    other areas: a point in the shadow of another object j sees cannot be refuted by j) or
    j's first returns on the points (they confirm); j's free space through the points
    refutes. The one area that is never a confirmation is the victim's own body as j sees
    it: j can never look through the victim, so a fake placed just in front of the victim
    would otherwise always be "confirmed" by every neighbour behind it; there it is no view
    (UNVERIFIED unless some neighbour's rays pass through it). Then every residual cluster
    (all of j's areas, j's witness returns)."""
    out = {}
    for nb in nbs:
        areas = [a for a in nb.areas if not (a.tag == "body" and a.index == victim_body)]
        row = []
        for i, b in enumerate(p.boxes):
            xy = b.points_m[:, :2]
            depth = float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0)))) if xy.shape[0] else 0.0
            row.append(Subject(b.points_m, areas, depth, True, None, passed[nb.vehicle_id][i]))
        for r, c in enumerate(p.residual_clusters):
            q = p.points_m[c]
            depth = float(np.hypot(*(q[:, :2].max(axis=0) - q[:, :2].min(axis=0))))
            row.append(Subject(q, nb.areas, depth, False, pc.cluster_cell_m, passed[nb.vehicle_id][len(p.boxes) + r]))
        out[nb.vehicle_id] = row
    return out


def unsafe_region(p: Perception, va: VictimAreas, box_dec: list[Decision], res_dec: list[Decision],
                  nbs: list[NeighbourData], config: FdiiConfig, own_footprint_m: np.ndarray | None = None
                  ) -> tuple[list, list]:
    """Theorem 1 for the frame: (the verdict per box, residual cluster and body, the unsafe
    polygons). Every area that may shrink is judged cell by cell per neighbour in one pass
    (pointwise tests), and all areas' exact clips run in one batch (the same as area by area)."""
    pc = config.perception
    views = {nb.vehicle_id: view_polygons(nb, config.view_polygon_sides, pc.k_sigma) for nb in nbs}
    # the cells of every area that may shrink, judged per neighbour in one pass (pointwise tests)
    subjects = [("box", i, a, d) for i, (a, d) in enumerate(zip(va.boxes, box_dec))]
    subjects += [("residual", i, a, d) for i, (a, d) in enumerate(zip(va.residual, res_dec))]
    # what the reported bodies hide from the victim and the clutter clusters: real (never an
    # attack), shrunk only where a neighbour sees (Theorem 1); no verdict of their own
    subjects += [("unseen", a.index, a, _UNSEEN) for a in [*va.shadows, *va.clutter]]
    todo = [k for k, (_, _, a, d) in enumerate(subjects) if needs_cells(a, d.verdict)]
    cells = dict(zip(todo, area_cells_many([subjects[k][2] for k in todo], config.sample_spacing_m)))
    evidence: dict[int, dict] = {k: {} for k in todo}
    for nb in nbs:
        i_j, blind_j = views[nb.vehicle_id]
        for k, ev in zip(todo, cell_evidence([cells[k] for k in todo], nb, i_j, blind_j, pc.k_sigma)):
            evidence[k][nb.vehicle_id] = ev
    pieces: list[Piece] = []
    verdicts = []
    # every area's pieces, their exact clips run in one batch (the same as area by area)
    plans = [(a, d.verdict, cells.get(k), evidence.get(k)) for k, (_, _, a, d) in enumerate(subjects)]
    regions = regions_for_areas(plans, nbs, views, config.sample_spacing_m, pc.k_sigma)
    for (kind, i, a, d), (ps, ov) in zip(subjects, regions):
        pieces += ps
        if kind != "unseen":
            verdicts.append(verdict_of(kind, i, d, a.polygon_m, ov))
    for j, (b, a) in enumerate(zip(p.bodies, va.bodies)):
        pieces.append(Piece(a.polygon_m, "own"))
        verdicts.append(explained_verdict(len(p.boxes) + j, b.vehicle_id, a.polygon_m, b.points_m.shape[0]))
    # coverage (docs/coverage-issue9.md): where the victim has no view (beyond its range, as
    # beyond_range_pieces kept, but also occluded or below its beams), the neighbours' areas
    # minus every free space and the victim's own areas (unsafe_region.reported_pieces)
    if nbs:
        o = p.observation
        # I_A, the same rule as a neighbour's: an attacker can end a ray earlier (spoofed
        # returns) or remove its return (no evidence), never make it pass further
        fs_a = free_space(o.ranges_m, p.sensor, p.sensor_xyz, o.yaw_rad, pc.zeta_z_m, pc.min_obstacle_height_m,
                          o.column_start)
        # the range disc of the nearest position the victim may really be at (its pose bound)
        near_m = max(p.sensor.max_range_m - pc.k_sigma * p.sensor.pose_position_stddev_m, 0.0)
        pieces += reported_pieces(nbs, [fs_a, *(nb.free for nb in nbs)], va.all, own_footprint_m,
                                  config.sample_spacing_m, pc.k_sigma, (p.sensor_xyz[:2], near_m))
    unsafe = to_unsafe_polygons([pc_ for pc_ in pieces if pc_.polygon_m.shape[0] >= 3], config.ego_radius_m)
    return verdicts, unsafe


def exact_view(view: NeighbourView) -> NeighbourView:
    """j's view taken as exact in its own frame (no pose term in its areas or margins), for
    the per-pose tests of pose_hypotheses; its points are still pruned against the default
    map with its stated bound (``map_pose_stddev``)."""
    s = view.sensor
    mp = view.map_pose_stddev if view.map_pose_stddev is not None else \
        (s.pose_position_stddev_m, s.pose_yaw_stddev_rad)
    return replace(view, sensor=s.without_pose_error(),
                   map_pose_stddev=mp)


def _joint_evidence(ev: dict, loose: list[tuple[NeighbourView, NeighbourData]], p: Perception, roi: list,
                    static_map: SimMap | None, known_all: list[KnownBody], victim_body: int | None,
                    config: FdiiConfig, pair: dict) -> None:
    """ev[j][s] replaced by pose_hypotheses.joint_evidence for the neighbours in ``loose``
    (with a pose error relative to the victim: the stated ones, or a registration's;
    ``pair``: the victim's sensor with the sigmas of the pair), for the subjects whose
    decision it can change: counts per relative pose only add outside and take away
    inside, so a box already FAKE, or one that a neighbour's own returns on it keep real
    (its per-point counts contradict any fake: decide_box), and a residual cluster already
    PRA1 or below the detector's count prior are left as they are, and so is a residual
    cluster for a neighbour whose own returns lie on its footprint (the witness count: a real
    object there; kept as a veto, so no bound error can turn it into an attack). Only
    subjects within j's range (+ the bound) are judged, within the frame's budget of shifted
    points (pose_hypotheses.FRAME_BUDGET_POINTS; a pair over it keeps its per-point counts)."""
    pc = config.perception
    ids = [nb.vehicle_id for _, nb in loose]
    all_ids = list(ev)
    nk = len(p.boxes)
    todo = []
    for k, b in enumerate(p.boxes):
        evs = [ev[n][k] for n in all_ids]
        if decide_box(evs, config).verdict == "FAKE":
            continue
        if any(sees_surface(e, config) or (has_view(e, config) and box_outcome(e, config) == "REAL_SEEN")
               for e in evs):
            continue
        todo.append((k, b.points_m, True))
    for r, c in enumerate(p.residual_clusters):
        if len(c) < pc.min_box_points:
            continue
        if decide_residual([ev[n][nk + r] for n in all_ids], config).attack_class == "PRA1":
            continue
        todo.append((nk + r, p.points_m[c], False))
    if not todo:
        return
    exact = prepare_neighbours([exact_view(v) for v, _ in loose], p, roi, static_map, known_all, pc)
    budget = Budget()
    for vid, (_, nb), nb0 in zip(ids, loose, exact):
        areas_box = [a for a in nb0.areas if not (a.tag == "body" and a.index == victim_body)]
        row = ev[vid]
        for k, q, is_box in todo:
            d = float(np.hypot(*(q[:, :2].mean(axis=0) - nb0.sensor_xyz[:2])))
            if d > nb.sensor.max_range_m + 10.0:
                continue
            if not is_box and row[k].witness >= max(config.min_evidence_points, 1):
                continue
            depth = float(np.hypot(*(q[:, :2].max(axis=0) - q[:, :2].min(axis=0))))
            subj = Subject(q, areas_box if is_box else nb0.areas, depth, is_box, None, None)
            row[k] = joint_evidence(subj, row[k], nb0, p.sensor_xyz, pair[vid], nb.sensor, pc.k_sigma,
                                    budget=budget)


def register_neighbours(victim: NeighbourView, neighbours: list[NeighbourView], config: FdiiConfig,
                        static_map: SimMap | None = None, pruned: PrunedScan | None = None
                        ) -> tuple[list[NeighbourView], dict[str, Registration]]:
    """Each neighbour's view registered to the victim's frame where the check passes
    (registration.register_view; nothing to do without a stated pose error), and the
    registrations that were applied, by neighbour id. ``pruned``: the victim's scan as
    perception.pipeline.prune_scan gives it (with ``static_map`` and the perception config),
    if built (it holds the victim's returns and their wall mask)."""
    rc, pc = config.registration, config.perception
    if not rc.enabled or not neighbours:
        return list(neighbours), {}
    if not any(b > 0.0 for nb in neighbours for b in stated_bounds(victim.sensor, nb.sensor, pc.k_sigma)):
        return list(neighbours), {}
    on_wall = None
    if pruned is not None:
        pts, on_wall = pruned.above.points_m, pruned.on_map
    else:  # the returns above zeta^z only (victim_cloud keeps no others): not the whole observation
        pts = observe_above(victim.ranges_m, victim.extra_points_m, victim.sensor, victim.pose, pc.zeta_z_m,
                            victim.column_start).points_m
    cloud = victim_cloud(pts, victim, pc.zeta_z_m, pc.k_sigma, static_map, pc.map_margin_m, rc.cell_m, on_wall)
    out, applied = [], {}
    for nb in neighbours:
        v, reg = register_view(cloud, victim, nb, pc.k_sigma, pc.zeta_z_m, rc, static_map, pc.map_margin_m)
        out.append(v)
        if reg.ok:
            applied[nb.vehicle_id] = reg
    return out, applied


def run_fdii(victim: NeighbourView, neighbours: list[NeighbourView], config: FdiiConfig,
             static_map: SimMap | None, seq: int, stamp_ns: int, missing: tuple[str, ...] | list[str] = (),
             cpu_stage_ms: dict[str, float] | None = None, areas: VictimAreas | None = None) -> FdiiReport:
    """FDII of one frame of ``victim`` (its perception is computed unless given).

    ``areas``: the victim's areas already built by :func:`victim_areas` from
    ``victim.perception`` with exactly the bodies these ``neighbours`` report (the caller
    checks that); used only together with ``victim.perception``.

    ``neighbours``: the frames that arrived (each with pose, sensor and body); ``missing``:
    neighbours that were expected but are missing or late (reported; where only they could
    have seen, subjects stay UNVERIFIED and keep their whole area). ``cpu_stage_ms``, if given,
    is filled with this thread's CPU time per stage (the report's ``stage_ms`` are wall times).
    """
    if not isinstance(config, FdiiConfig):
        raise ValueError("run_fdii needs an FdiiConfig")
    ids = [n.vehicle_id for n in neighbours]
    if victim.vehicle_id in ids or len(set(ids)) != len(ids):
        raise ValueError("neighbours must be distinct vehicles other than the victim")
    pc = config.perception
    t0, c0 = time.perf_counter(), time.thread_time()
    # the victim's returns above the ground and their wall mask: the registration's and the
    # perception's (neither depends on the neighbours)
    pruned = None if victim.perception is not None else \
        prune_scan(victim.ranges_m, victim.extra_points_m, victim.sensor, victim.pose, static_map, pc,
                   victim.column_start)
    neighbours, registered = register_neighbours(victim, neighbours, config, static_map, pruned)
    if registered and victim.perception is not None:
        # the registered bodies are where the victim's perception must look for them
        kbs = [kb for kb in _known_bodies(victim, neighbours) if kb.vehicle_id != victim.vehicle_id]
        if not same_explanation(victim.perception, kbs, pc):
            victim = replace(victim, perception=None)
        areas = None
    known_all = _known_bodies(victim, neighbours)
    others = [kb for kb in known_all if kb.vehicle_id != victim.vehicle_id]
    p = victim.perception or perceive(victim.ranges_m, victim.extra_points_m, victim.sensor, victim.pose,
                                      static_map, pc, victim.body_pose, victim.body, others,
                                      column_start=victim.column_start, pruned=pruned)
    va = areas if areas is not None and victim.perception is not None else \
        victim_areas(p, victim.vehicle_id, others, pc.k_sigma, pc.cluster_cell_m, static_map)
    t1, c1 = time.perf_counter(), time.thread_time()
    roi = [a.polygon_m for a in [*va.boxes, *va.residual, *va.shadows, *va.clutter]]
    nbs: list[NeighbourData] = []
    if roi:
        nbs = prepare_neighbours(neighbours, p, roi, static_map, known_all, pc)
    t2, c2 = time.perf_counter(), time.thread_time()
    victim_body = next((i for i, kb in enumerate(known_all) if kb.vehicle_id == victim.vehicle_id), None)
    # the neighbours' 3-D beam evidence on every subject's points, one pass per neighbour
    subj = [b.points_m for b in p.boxes] + [p.points_m[c] for c in p.residual_clusters]
    cuts = np.cumsum([0] + [q.shape[0] for q in subj])
    allp = np.concatenate(subj) if subj else np.zeros((0, 3))
    passed = {}
    # a registered neighbour is in the victim's frame: its sensor's sigmas are the relative
    # ones, and the victim's own pose bound does not enter the pair's tests
    exact = p.sensor.without_pose_error()
    pair = {nb.vehicle_id: exact if nb.vehicle_id in registered else p.sensor for nb in nbs}
    for nb in nbs:
        ev = beam_evidence(allp, nb, p.sensor_xyz, pair[nb.vehicle_id], pc.k_sigma)
        passed[nb.vehicle_id] = [ev[lo:hi] for lo, hi in zip(cuts[:-1], cuts[1:])]
    # Lemma 2 for every subject against each neighbour, one pass per neighbour (scan_match_many)
    subj_match = _subjects(p, nbs, passed, victim_body, pc)
    ev = {nb.vehicle_id: scan_match_many(subj_match[nb.vehicle_id], nb, p.sensor_xyz, pair[nb.vehicle_id],
                                         pc.k_sigma)
          for nb in nbs}
    # the neighbours not registered: Lemma 2 per relative pose within the stated bound, for
    # the whole subject at once (pose_hypotheses), instead of the whole bound per point
    loose = [(v, nb) for v, nb in zip(neighbours, nbs)
             if any(b > 0.0 for b in stated_bounds(pair[nb.vehicle_id], nb.sensor, pc.k_sigma))] if nbs else []
    if loose:
        _joint_evidence(ev, loose, p, roi, static_map, known_all, victim_body, config, pair)
    nk = len(p.boxes)
    box_dec = [decide_box([ev[nb.vehicle_id][i] for nb in nbs], config) for i in range(nk)]
    res_dec: list[Decision] = [decide_residual([ev[nb.vehicle_id][nk + r] for nb in nbs], config)
                               for r in range(len(p.residual_clusters))]
    t3, c3 = time.perf_counter(), time.thread_time()
    # coverage: no neighbour piece over the victim itself
    own = next((kb for kb in known_all if kb.vehicle_id == victim.vehicle_id), None)
    verdicts, unsafe = unsafe_region(p, va, box_dec, res_dec, nbs, config, None if own is None else own.footprint_m)
    t4, c4 = time.perf_counter(), time.thread_time()
    decisions = box_dec + res_dec
    cls = frame_class(decisions)
    stage = {"perception_ms": (t1 - t0) * 1e3, "neighbours_ms": (t2 - t1) * 1e3, "scan_match_ms": (t3 - t2) * 1e3,
             "unsafe_region_ms": (t4 - t3) * 1e3}
    if cpu_stage_ms is not None:
        cpu_stage_ms.update({"perception_ms": (c1 - c0) * 1e3, "neighbours_ms": (c2 - c1) * 1e3,
                             "scan_match_ms": (c3 - c2) * 1e3, "unsafe_region_ms": (c4 - c3) * 1e3})
    return build_report(victim.vehicle_id, seq, stamp_ns, cls, verdicts, unsafe, tuple(ids), tuple(missing),
                        any(d.verdict == "DISAGREE" for d in decisions), stage)
