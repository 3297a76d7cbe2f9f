"""The attacker of the paper's threat model (section 3.B): one victim LiDAR at a time.

- NEO (relay attack): the returns of a fake vertical cylinder (section 5.A: radius 1 m,
  8 m ahead) are injected on the victim's own beams (a relay spoofer fires in sync with the
  beams it sees), where the fake surface is nearer than the true return. A real spoofer has
  a point budget (published attacks: up to about 200 points in a narrow angle); when the
  fake object would need more returns, the injected set is thinned uniformly to the budget
  and the ground truth reports both numbers.
- PRA (physical removal): every beam that passes through the spoof cylinder (radius 1.3 m
  for PRA2, 0.4 m for PRA3, 8 m ahead) loses its true return (NaN), and the spoofer's
  points, Gaussian noise inside the cylinder (section 5.A), arrive as off-grid returns in
  ``extra_points_m`` (sensor frame), one per spoofed beam; with ``attack.spoof_points`` only
  that many of them (a sparse pattern, fewer than the detector boxes: the paper's e' that
  the victim's detector does not see as an object, section 4.A), every beam through the
  cylinder still losing its true return.
- AO: a physical object in every world (see :mod:`sim_harness.world`); nothing to tamper.

The spoofer covers at most ``max_angle_deg`` of azimuth around the spoof area's bearing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_harness.scenario import AttackConfig


@dataclass(frozen=True, eq=False)
class Tamper:
    """What the attacker did to one scan."""

    ranges_m: np.ndarray
    """The tampered organised scan (C, W) float32."""
    spoofed_mask: np.ndarray
    """(C, W) bool: beams whose value the attacker set (injected, or removed)."""
    extra_points_m: np.ndarray
    """(N, 3) float32 off-grid injected points, sensor frame (PRA)."""
    requested_points: int = 0
    """NEO: returns the fake object would produce; injected = spoofed_mask.sum()."""


def ray_cylinder(origin_m: np.ndarray, dirs: np.ndarray, center_m, radius_m: float,
                 height_m: float) -> np.ndarray:
    """Entry distance of unit rays into a vertical cylinder z in [0, height] (inf: no hit).

    A ray starting inside gets 0.
    """
    o = np.asarray(origin_m, dtype=float)
    d = dirs.reshape(-1, 3)
    ox, oy = o[0] - center_m[0], o[1] - center_m[1]
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    b = 2 * (ox * d[:, 0] + oy * d[:, 1])
    c = ox * ox + oy * oy - radius_m ** 2
    disc = b * b - 4 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        t0 = np.where(a > 1e-12, (-b - sq) / (2 * a), np.where(c <= 0, -np.inf, np.inf))
        t1 = np.where(a > 1e-12, (-b + sq) / (2 * a), np.where(c <= 0, np.inf, -np.inf))
        t0 = np.where(disc >= 0, t0, np.inf)
        t1 = np.where(disc >= 0, t1, -np.inf)
        # slab in z
        z0 = (0.0 - o[2]) / d[:, 2]
        z1 = (height_m - o[2]) / d[:, 2]
    flat = np.abs(d[:, 2]) < 1e-12
    inside_z = (o[2] >= 0) & (o[2] <= height_m)
    zlo = np.where(flat, np.where(inside_z, -np.inf, np.inf), np.minimum(z0, z1))
    zhi = np.where(flat, np.where(inside_z, np.inf, -np.inf), np.maximum(z0, z1))
    lo = np.maximum(np.maximum(t0, zlo), 0.0)
    hi = np.minimum(t1, zhi)
    return np.where(hi >= lo, lo, np.inf).reshape(dirs.shape[:-1])


def spoof_entry(dirs: np.ndarray, origin_m: np.ndarray, attack: AttackConfig) -> np.ndarray:
    """(C, W) entry distance into the spoof cylinder, inf outside the spoofer's angular window.

    Every channel of a column shares its azimuth, so only the window's columns are tested.
    """
    bearing = math.atan2(attack.center[1] - origin_m[1], attack.center[0] - origin_m[0])
    az = np.arctan2(dirs[0, :, 1], dirs[0, :, 0])
    off = (az - bearing + np.pi) % (2 * np.pi) - np.pi
    cols = np.flatnonzero(np.abs(off) <= math.radians(attack.max_angle_deg) / 2)
    t = np.full(dirs.shape[:2], np.inf)
    if cols.size:
        t[:, cols] = ray_cylinder(origin_m, dirs[:, cols], attack.center, attack.radius, attack.height)
    return t


def apply_neo(ranges_m: np.ndarray, dirs_world: np.ndarray, origin_m: np.ndarray, attack: AttackConfig,
              max_range_m: float, noise_stddev_m: float, rng: np.random.Generator) -> Tamper:
    """Inject a fake cylinder's returns, at most ``attack.point_budget`` of them."""
    t = spoof_entry(dirs_world, origin_m, attack)
    cand = (t <= max_range_m) & (t > 0) & ~(ranges_m <= t)
    idx = np.flatnonzero(cand)
    requested = int(idx.size)
    if requested > attack.point_budget:
        idx = idx[np.unique(np.linspace(0, requested - 1, attack.point_budget).round().astype(int))]
    mask = np.zeros(ranges_m.shape, dtype=bool)
    mask.flat[idx] = True
    out = ranges_m.copy()
    noise = np.clip(rng.normal(0.0, noise_stddev_m, idx.size), -3 * noise_stddev_m, 3 * noise_stddev_m)
    out.flat[idx] = (t.flat[idx] + noise).astype(np.float32)
    return Tamper(out, mask, np.zeros((0, 3), np.float32), requested)


def apply_pra(ranges_m: np.ndarray, dirs_world: np.ndarray, origin_m: np.ndarray, yaw_rad: float,
              attack: AttackConfig, max_range_m: float, rng: np.random.Generator) -> Tamper:
    """Remove every return behind the spoof cylinder; inject Gaussian points inside it (one
    per removed beam, or ``attack.spoof_points`` of them)."""
    t = spoof_entry(dirs_world, origin_m, attack)
    mask = (t <= max_range_m) & ~(ranges_m < t)
    out = ranges_m.copy()
    out[mask] = np.nan
    n = int(mask.sum())
    if attack.spoof_points is not None:
        n = min(n, attack.spoof_points)
    pts = gaussian_cylinder_points(n, attack.center, attack.radius, attack.height, rng)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rel = pts - np.asarray(origin_m, dtype=float)
    sensor = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], axis=1)
    return Tamper(out, mask, sensor.astype(np.float32), 0)


def tracking_center(sensor_xy, target_xy, target_radius_m: float, attack: AttackConfig,
                    body_clear_m: float = 0.0) -> tuple[float, float] | None:
    """Where a PRA that keeps ``attack.track`` hidden puts its spoof cylinder this frame: on
    the victim sensor's line of sight to the target, ``standoff_m`` ahead, pulled closer
    when the target is nearer (the cylinder stays 0.1 m clear of it). None when it cannot
    sit between them without spanning more than ``max_angle_deg`` from the sensor (the
    spoofer's limit) or with its near edge within ``body_clear_m`` of the sensor (inside
    the victim's own body): that frame is not attacked and the target shows."""
    sx, sy = float(sensor_xy[0]), float(sensor_xy[1])
    dx, dy = float(target_xy[0]) - sx, float(target_xy[1]) - sy
    d = math.hypot(dx, dy)
    s = min(attack.standoff_m, d - target_radius_m - attack.radius - 0.1)
    nearest = max(attack.radius / math.sin(math.radians(attack.max_angle_deg) / 2.0), body_clear_m + attack.radius)
    if d <= 1e-9 or s < nearest:
        return None
    return sx + s * dx / d, sy + s * dy / d


def gaussian_cylinder_points(n: int, center_m, radius_m: float, height_m: float,
                             rng: np.random.Generator) -> np.ndarray:
    """``n`` world points: xy ~ N(center, (r/2)^2) truncated to the disc, z ~ N(h/2, (h/4)^2)
    truncated to [0.05 h, h]."""
    out = np.zeros((0, 3))
    while len(out) < n:
        m = 2 * (n - len(out)) + 8
        xy = rng.normal(0.0, radius_m / 2, (m, 2))
        z = rng.normal(height_m / 2, height_m / 4, m)
        ok = (np.hypot(xy[:, 0], xy[:, 1]) <= radius_m) & (z >= 0.05 * height_m) & (z <= height_m)
        out = np.concatenate([out, np.c_[xy[ok] + np.asarray(center_m), z[ok]]])
    return out[:n]
