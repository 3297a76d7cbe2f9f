"""The brain's perception + FDII stage: wire messages in, pure pipeline, wire messages out.

Decodes neighbours' ScanFrames (strict codec; a frame whose shape disagrees with its sensor
model, or whose ranges exceed the sensor's stated range, is refused), builds the
:class:`services.fdii.NeighbourView` of each, runs :func:`services.fdii.run_fdii`, and picks
the unsafe polygons the controller should respect.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from proto.errors import WireError
from proto.fdii import FdiiReport
from proto.occupied import OccupiedAreas
from proto.scan import ScanFrame
from proto.scan_codec import decode_scan
from proto.sim import SimLidar, SimMap, SimState
from services.fdii import FdiiConfig, NeighbourView, occupied_areas_message, run_fdii, victim_areas
from services.fdii.pipeline import with_bodies
from services.perception import perceive
from services.perception.bodies import KnownBody
from services.perception.geometry import boundary_distance
from services.perception.prune import wall_footprint
from services.perception.reuse import same_explanation


def neighbour_view(sf: ScanFrame) -> NeighbourView:
    """ScanFrame -> NeighbourView (decoded scan); WireError if the scan does not fit the frame."""
    dec = decode_scan(sf.scan, max_columns=sf.sensor.columns)
    if dec.ranges_m.shape != (sf.sensor.channels, sf.column_count):
        raise WireError(f"scan of {sf.vehicle_id} is {dec.ranges_m.shape}, frame says "
                        f"({sf.sensor.channels}, {sf.column_count})", "shape")
    # the largest range (float32, as before), NaN (no return) ignored: the decoder's ranges are
    # finite or NaN, so this is the maximum of the finite ranges (NaN if none: passes as before)
    top = np.fmax.reduce(dec.ranges_m, axis=None) if dec.ranges_m.size else np.float32(np.nan)
    if top > sf.sensor.max_range_m * 1.05 + 0.1:
        raise WireError(f"{sf.vehicle_id}: range {top:.1f} m beyond its sensor's "
                        f"{sf.sensor.max_range_m} m", "implausible")
    if dec.extra_points_m.size and np.abs(dec.extra_points_m).max() > sf.sensor.max_range_m * 1.05 + 0.1:
        raise WireError(f"{sf.vehicle_id}: off-grid return beyond its sensor range", "implausible")
    return NeighbourView(sf.vehicle_id, dec.ranges_m, sf.sensor, sf.pose, sf.body_pose, sf.body,
                         dec.extra_points_m, sf.column_start)


def _body_key(kb: KnownBody) -> str:
    return kb.vehicle_id


class FdiiStage:
    """Perception of our own scan, FDII with the neighbours' frames, and the region for MPC."""

    def __init__(self, config: FdiiConfig | None = None, max_polygons: int | None = None) -> None:
        self.config = config or FdiiConfig()
        self.max_polygons = max_polygons
        self._bodies: dict[str, KnownBody] = {}
        self.counters: Counter[str] = Counter()
        """perception_reused / perceived_again per frame (how often run_fdii perceives twice)."""
        self.last_reused = False
        """Whether the last assess kept the given perception (else run_fdii perceived again)."""
        self._own_areas: tuple[object, list[KnownBody], object] | None = None
        """(perception, the bodies it was perceived with, its VictimAreas) of our last frame."""

    def perceive_own(self, lidar: SimLidar, static_map: SimMap) -> tuple[object, OccupiedAreas]:
        """Perception of our own frame with the neighbours' last reported bodies."""
        bodies = sorted(self._bodies.values(), key=_body_key)  # the order run_fdii explains them in
        p = perceive(lidar.ranges_m, lidar.extra_points_m, lidar.sensor, lidar.pose, static_map,
                     self.config.perception, lidar.body_pose, lidar.body, bodies)
        va = victim_areas(p, lidar.vehicle_id, bodies, self.config.perception.k_sigma,
                          self.config.perception.cluster_cell_m, static_map)
        self._own_areas = (p, bodies, va)
        return p, occupied_areas_message(lidar.vehicle_id, lidar.seq, lidar.stamp_ns, lidar.pose, va.all)

    def assess(self, lidar: SimLidar, perception, views: list[NeighbourView], missing: list[str],
               static_map: SimMap) -> FdiiReport:
        """run_fdii on our frame and the neighbours' frames that arrived in time.

        Our perception is reused when the replying neighbours' bodies, where they report
        them now, explain exactly the points it explained (perception.reuse.same_explanation:
        then perceive() would give the same perception); otherwise run_fdii perceives again.
        Its areas are reused with it: whole when the replying neighbours report exactly the
        bodies they were built with, else with the bodies' areas and shadows built again
        (pipeline.with_bodies: run_fdii would build the same areas).
        """
        for v in views:
            kb = v.known_body()
            if kb is not None:
                self._bodies[v.vehicle_id] = kb
        replying = [kb for kb in (v.known_body() for v in views) if kb is not None]
        reuse = perception is not None and same_explanation(perception, replying, self.config.perception)
        self.counters["perception_reused" if reuse else "perceived_again"] += 1
        self.last_reused = reuse
        victim = NeighbourView(lidar.vehicle_id, lidar.ranges_m, lidar.sensor, lidar.pose, lidar.body_pose,
                               lidar.body, lidar.extra_points_m, 0, perception if reuse else None)
        areas = None
        if reuse and self._own_areas is not None and self._own_areas[0] is perception:
            own, bodies, va = self._own_areas
            pc = self.config.perception
            areas = va if sorted(replying, key=_body_key) == bodies else \
                with_bodies(va, own, lidar.vehicle_id, replying, pc.k_sigma, static_map)
        return run_fdii(victim, views, self.config, static_map, lidar.seq, lidar.stamp_ns, tuple(sorted(set(missing))),
                        areas=areas)

    def unsafe_polygons(self, report: FdiiReport | None, state: SimState,
                        static_map: SimMap | None = None) -> tuple[list[np.ndarray], list[bool]]:
        """What the controller must stay out of, nearest the ego first: the unsafe region of
        the latest FDII report and the default map's walls (the admissible state set X of
        eq. 5), and per polygon whether its content may move (the unsafe region: a pedestrian
        may walk; walls: no), for :meth:`services.control.SafeController.step`.

        All of them by default (``max_polygons`` None): the controller drops the ones it
        cannot reach within its horizon and merges the rest into a superset if still too many
        (fail-safe). A cap keeps only the nearest (distance 0 for a polygon holding the ego)
        and can drop a relevant polygon; it is for tools that want a short list."""
        ego = state.x[:2] if state.model == "double_integrator" else state.x[1:3]
        polys = []
        if report is not None:
            polys += [(u.vertices_m, True) for u in report.unsafe_region if u.vertices_m.shape[0] >= 3]
        if static_map is not None:
            polys += [(wall_footprint(w), False) for w in static_map.walls]
        polys.sort(key=lambda vm: boundary_distance(ego, vm[0]))  # an ego inside is nearest its own edge
        if self.max_polygons is not None:
            polys = polys[: self.max_polygons]
        return [v for v, _ in polys], [m for _, m in polys]
