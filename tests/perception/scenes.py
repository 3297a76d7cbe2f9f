"""A tiny open3d ray-cast helper for property tests: ground plane plus convex obstacles."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d

from proto.scan import SensorModel


def sensor(channels: int = 32, columns: int = 1024, max_range_m: float = 50.0, noise_bound_m: float = 0.06) -> SensorModel:
    return SensorModel(np.deg2rad(np.linspace(10.0, -30.0, channels)), -math.pi, 2 * math.pi / columns, columns,
                       max_range_m, noise_bound_m)


def cylinder(x: float, y: float, r: float, h: float) -> o3d.t.geometry.TriangleMesh:
    m = o3d.t.geometry.TriangleMesh.create_cylinder(radius=r, height=h, resolution=48)
    m.translate(np.array([x, y, h / 2]))
    return m


def box(x: float, y: float, length: float, width: float, h: float, yaw: float) -> o3d.t.geometry.TriangleMesh:
    m = o3d.t.geometry.TriangleMesh.create_box(length, width, h)
    m.translate(np.array([-length / 2, -width / 2, 0.0]))
    c, s = math.cos(yaw), math.sin(yaw)
    m.rotate(o3d.core.Tensor(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])), o3d.core.Tensor(np.zeros(3)))
    m.translate(np.array([x, y, 0.0]))
    return m


def ground() -> o3d.t.geometry.TriangleMesh:
    m = o3d.t.geometry.TriangleMesh.create_box(1000.0, 1000.0, 0.1)
    m.translate(np.array([-500.0, -500.0, -0.1]))
    return m


def cast(meshes, s: SensorModel, xyz: tuple[float, float, float], yaw: float, rng: np.random.Generator,
         sigma_m: float = 0.02) -> np.ndarray:
    """Organised ranges (C, W) from a sensor at ``xyz`` with heading ``yaw``; noise clipped at 3 sigma."""
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(m)
    el = s.elevation_rad[:, None]
    az = s.azimuth_rad()[None, :] + yaw
    d = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), axis=-1)
    o = np.broadcast_to(np.asarray(xyz, float), d.shape)
    rays = np.concatenate([o, d], axis=-1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    noise = np.clip(rng.normal(0, sigma_m, t.shape), -3 * sigma_m, 3 * sigma_m)
    r = t + noise
    r[~np.isfinite(t) | (t > s.max_range_m)] = np.nan
    return r.astype(np.float32)
