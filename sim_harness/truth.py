"""Ground truth per LiDAR frame and vehicle (never sent to a vehicle).

The attack class follows the paper's threat model (section 3.B): NONE, NEO, PRA1/2/3 or
AO. PRA is split by how much of the spoofed area an uncompromised LiDAR observes; here by
ray-casting from every neighbour within communication range to sample points of the spoof
cylinder (footprint grid x a few heights; a footprint sample counts as seen if any of its
heights is seen): the best-placed neighbour's visible fraction f gives PRA1 for f >= 0.95,
PRA3 for f <= 0.05 and PRA2 between. A sample is seen if it is within the neighbour's range
and vertical field of view and the segment to it crosses no real object (the neighbour's
own body excepted).

The AO check runs the vehicles' own detector (``services.perception.perceive``) on a scan:
the object is missed if no detected box's footprint intersects the object's footprint. A
vehicle's frame is AO only if its scan has at least :func:`ao_min_returns` returns on the
object above the ground threshold zeta^z (the detector's count prior); with fewer the object is below any detector's
resolution for that vehicle and its frame is NONE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim_harness.geometry import convex_overlap
from sim_harness.lidar import LidarConfig
from sim_harness.raycast import CastScene

PRA1_MIN_VISIBLE = 0.95
PRA3_MAX_VISIBLE = 0.05


@dataclass(frozen=True, eq=False)
class VehicleTruth:
    """Truth for one vehicle's LiDAR frame ``seq``."""

    vehicle_id: str
    seq: int
    label: str
    spoofed_mask: np.ndarray
    """(C, W) bool: beams the attacker set (NEO: injected; PRA: removed)."""
    extra_spoofed: int = 0
    """Off-grid injected points (all of ``extra_points_m`` are spoofed)."""
    returns_per_object: dict[str, int] = field(default_factory=dict)
    neo_requested_points: int = 0
    neo_budget_exceeded: bool = False
    pra_visible_fraction: float | None = None
    """PRA and NEO: share of the spoof (or fake) cylinder the best-placed neighbour sees."""
    pra_best_neighbour: str | None = None
    neo_beam_visible_fraction: float | None = None
    """NEO: share of the injected points some neighbour's actual beam passes (beam_visible_fraction)."""
    ao_check: str | None = None
    ao_returns_above_ground: int = 0
    """AO: this vehicle's returns on the adversarial object above zeta^z (what a detector sees)."""
    """AO: ``missed``, ``detected`` or ``unavailable`` (detector not importable)."""
    notes: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class FrameTruth:
    tick: int
    stamp_ns: int
    footprints: dict[str, np.ndarray]
    vehicles: dict[str, VehicleTruth]


def pra_label(fraction: float) -> str:
    if fraction >= PRA1_MIN_VISIBLE:
        return "PRA1"
    if fraction <= PRA3_MAX_VISIBLE:
        return "PRA3"
    return "PRA2"


def spoof_area_samples(center_m, radius_m: float, height_m: float, spacing_m: float | None = None):
    """Footprint grid points inside the disc (n, 2) and sample heights (k,)."""
    step = spacing_m or max(radius_m / 6.0, 0.02)
    g = np.arange(-radius_m + step / 2, radius_m, step)
    xx, yy = np.meshgrid(g, g)
    ok = np.hypot(xx, yy) <= radius_m
    pts = np.stack([xx[ok] + center_m[0], yy[ok] + center_m[1]], axis=1)
    if len(pts) == 0:
        pts = np.array([center_m], dtype=float)
    return pts, np.array([0.1, 0.5, 0.9]) * height_m


def visible_fraction(scene: CastScene, sensor_xyz: np.ndarray, cfg: LidarConfig, own_name: str,
                     footprint_pts: np.ndarray, heights: np.ndarray) -> float:
    """Share of footprint samples this sensor sees at one or more of the heights."""
    n, k = len(footprint_pts), len(heights)
    targets = np.concatenate([np.c_[footprint_pts, np.full(n, h)] for h in heights])
    vec = np.asarray(sensor_xyz, dtype=float) - targets
    dist = np.linalg.norm(vec, axis=1)
    dirs = vec / dist[:, None]
    elev = np.degrees(np.arcsin(np.clip(-dirs[:, 2], -1, 1)))
    in_view = (dist <= cfg.range) & (elev <= cfg.upper_fov + 1e-6) & (elev >= cfg.lower_fov - 1e-6)
    # cast from the target back to the sensor: the first thing met must be the sensor's own
    # body (or nothing) before reaching the sensor
    t, _, obj = scene.first_hit(targets, dirs)
    names = np.array(list(scene.names) + [""], dtype=object)[obj]
    clear = ~np.isfinite(t) | (t >= dist - 1e-3) | (names == own_name)
    seen = (in_view & clear).reshape(k, n).any(axis=0)
    return float(seen.mean())


def _perception_config():
    """The vehicles' PerceptionConfig (its zeta^z and count prior define what a detector can
    see), or None when services.perception is not importable."""
    try:
        from services.perception import PerceptionConfig
    except ImportError:
        return None
    return PerceptionConfig()


def _zeta_z() -> float:
    cfg = _perception_config()
    return 0.2 if cfg is None else cfg.zeta_z_m


def beam_visible_fraction(points_m: np.ndarray, scans: list[tuple[np.ndarray, np.ndarray, float, object]]) -> float:
    """Largest share, over the neighbours, of the (fake) points above zeta^z that the neighbour's
    actual beams pass (one neighbour decides, services.fdii.decision): in the column nearest to
    the point's direction, the two channels just below and just above it both returned beyond
    it: no object taller than the beam gap can stand there (a beam without a return is no
    evidence: it may be a dropout, and the vehicles treat it so). ``scans``: (true ranges (C, W), sensor xyz, sensor yaw, SensorModel)
    per neighbour. Line of sight alone is not enough: between two beams a neighbour sees nothing.
    """
    p = np.asarray(points_m, dtype=float).reshape(-1, 3)
    p = p[p[:, 2] > _zeta_z()]                      # o^z <= zeta^z is ground for every detector
    if p.shape[0] == 0:
        return 0.0
    best = 0.0
    for ranges, xyz, yaw, sm in scans:
        seen = np.zeros(p.shape[0], dtype=bool)
        d = p - np.asarray(xyz, dtype=float)[None, :]
        dh = np.hypot(d[:, 0], d[:, 1])
        d3 = np.hypot(dh, d[:, 2])
        el = np.arctan2(d[:, 2], dh)
        e = np.asarray(sm.elevation_rad)
        order = np.argsort(e)
        cf = np.interp(el, e[order], np.arange(e.size))
        in_fov = (el >= e.min()) & (el <= e.max())
        col = np.rint((np.arctan2(d[:, 1], d[:, 0]) - yaw - sm.azimuth_start_rad) / sm.azimuth_step_rad)
        col = col.astype(int) % sm.columns
        ok = in_fov.copy()
        for ci in (np.floor(cf), np.ceil(cf)):     # the beams just below and above the point
            r = np.asarray(ranges)[order[np.clip(ci.astype(int), 0, e.size - 1)], col]
            with np.errstate(invalid="ignore"):
                ok &= np.isfinite(r) & (r > d3 + 0.05)   # no return is no evidence (dropout)
        seen |= ok
        best = max(best, float(seen.mean()))
    return best


def ao_min_returns() -> int:
    """Fewest returns on the adversarial object for AO to be a detector failure: the
    detector's own count prior (``PerceptionConfig.min_box_points``). With fewer, no
    detector could box it (below its resolution): not an attack on that vehicle."""
    cfg = _perception_config()
    return 8 if cfg is None else int(cfg.min_box_points)


def returns_above_ground(ranges_m: np.ndarray, mask: np.ndarray, elevation_rad: np.ndarray, height_m: float) -> int:
    """Returns in ``mask`` above zeta^z (the paper's ground threshold): a detector on the
    paper's pipeline sees only those (o^z <= zeta^z is ground)."""
    zeta_z = _zeta_z()
    r = np.where(mask, ranges_m, np.nan)
    with np.errstate(invalid="ignore"):
        z = height_m + r * np.sin(np.asarray(elevation_rad))[:, None]
        return int((mask & (z > zeta_z)).sum())


def ao_detector_check(ranges_m, extra_points_m, sensor, pose, sim_map, ao_footprint) -> tuple[str, str]:
    """Run the vehicles' detector on a scan: (``missed``/``detected``/``unavailable``, detail)."""
    try:
        from services.perception import PerceptionConfig, perceive
    except ImportError as e:
        return "unavailable", f"services.perception is not importable ({e})"
    p = perceive(ranges_m, extra_points_m, sensor, pose, sim_map, PerceptionConfig())
    hits = [i for i, b in enumerate(p.boxes) if convex_overlap(np.asarray(b.footprint_m), ao_footprint)]
    if hits:
        return "detected", f"box(es) {hits} of {len(p.boxes)} intersect the AO object's footprint"
    return "missed", f"{len(p.boxes)} box(es), none on the AO object"


def neighbours_in_range(positions: dict[str, tuple[float, float]], victim: str, comm_range_m: float) -> list[str]:
    vx, vy = positions[victim]
    return [j for j, (x, y) in positions.items() if j != victim and math.hypot(x - vx, y - vy) <= comm_range_m]
