"""A small synthetic street, ray-cast into an organised LiDAR scan for the codec benchmark.

Stand-in for the harness LiDAR model (``sim_harness/lidar.py``, issue 2 "Benchmark": the
bench uses the harness model once it exists, and until then "its own ray-cast street
scene"). The scene is built in the sensor frame (x forward along the street, z up, sensor
at the origin, ``SENSOR_HEIGHT_M`` above the road):

- a ground plane (a flat 400 m x 400 m slab, so rays beyond the LiDAR's range find nothing),
- two building rows, one on each side of the street, with a gap (a side street) in each,
- a few cars (boxes) parked or driving at random positions,
- one pedestrian (a vertical cylinder) on the pavement.

Every ray of a ``channels x columns`` grid is cast with open3d's ``RaycastingScene``, the
hit distance gets Gaussian range noise (``NOISE_SIGMA_M``) and anything farther than
``MAX_RANGE_M`` (or no hit at all) becomes NaN, the "no return" of the wire contract.
All randomness comes from the caller's ``np.random.Generator``.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

#: height of the sensor above the road [m]
SENSOR_HEIGHT_M = 1.8
#: maximum range of the LiDAR; farther hits are no return (NaN) [m]
MAX_RANGE_M = 100.0
#: standard deviation of the Gaussian range noise [m]
NOISE_SIGMA_M = 0.02
#: elevation of the top and bottom channel [deg] (a 64-beam automotive spinning LiDAR)
ELEVATION_TOP_DEG = 2.0
ELEVATION_BOTTOM_DEG = -24.8
#: half-width of the street between the building fronts [m]
STREET_HALF_WIDTH_M = 9.0


def beam_angles(channels: int, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """Elevation (top channel first) and azimuth tables of the scan grid [rad].

    Elevations are evenly spaced from ``ELEVATION_TOP_DEG`` down to ``ELEVATION_BOTTOM_DEG``;
    azimuths cover a full turn from -pi (behind, turning counter-clockwise) in equal steps.
    """
    elevation = np.deg2rad(np.linspace(ELEVATION_TOP_DEG, ELEVATION_BOTTOM_DEG, channels))
    azimuth = -np.pi + 2.0 * np.pi * np.arange(columns) / columns
    return elevation, azimuth


def _box(size_xyz: tuple[float, float, float], centre_xyz: tuple[float, float, float],
         yaw_rad: float = 0.0) -> o3d.t.geometry.TriangleMesh:
    """An axis-aligned box of the given size, rotated by ``yaw_rad`` about z and centred."""
    mesh = o3d.t.geometry.TriangleMesh.create_box(*size_xyz)
    mesh.translate(-0.5 * np.asarray(size_xyz))
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    mesh.rotate(o3d.core.Tensor(rot), o3d.core.Tensor(np.zeros(3)))
    mesh.translate(np.asarray(centre_xyz, dtype=np.float64))
    return mesh


def _scene_meshes(rng: np.random.Generator) -> list[o3d.t.geometry.TriangleMesh]:
    """Ground, two building rows with a side-street gap, 3-5 cars and one pedestrian."""
    ground_z = -SENSOR_HEIGHT_M
    meshes = [_box((400.0, 400.0, 0.2), (0.0, 0.0, ground_z - 0.1))]
    for side in (-1.0, 1.0):
        gap_x = rng.uniform(-40.0, 40.0)
        gap_w = rng.uniform(8.0, 14.0)
        front = side * (STREET_HALF_WIDTH_M + rng.uniform(-0.5, 0.5))
        depth = 10.0
        y = front + side * depth / 2.0
        height = rng.uniform(8.0, 20.0)
        z = ground_z + height / 2.0
        left_len = gap_x - gap_w / 2.0 + 150.0
        right_len = 150.0 - (gap_x + gap_w / 2.0)
        meshes.append(_box((left_len, depth, height), (-150.0 + left_len / 2.0, y, z)))
        meshes.append(_box((right_len, depth, height), (150.0 - right_len / 2.0, y, z)))
    for _ in range(int(rng.integers(3, 6))):
        lane_y = rng.choice([-6.5, -3.0, 3.0, 6.5]) + rng.uniform(-0.3, 0.3)
        x = rng.uniform(-30.0, 30.0)
        if abs(x) < 4.0:
            x += np.copysign(5.0, x if x != 0 else 1.0)
        meshes.append(_box((4.5, 1.8, 1.5), (x, lane_y, ground_z + 0.75),
                           yaw_rad=rng.uniform(-0.1, 0.1)))
    ped = o3d.t.geometry.TriangleMesh.create_cylinder(radius=0.3, height=1.75, resolution=24)
    side = rng.choice([-1.0, 1.0])
    ped.translate(np.array([rng.uniform(3.0, 15.0), side * (STREET_HALF_WIDTH_M - 1.0),
                            ground_z + 0.875]))
    meshes.append(ped)
    return meshes


def street_scan(rng: np.random.Generator, channels: int = 64,
                columns: int = 1024) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray-cast one organised scan of a random street scene.

    Returns ``(ranges_m, elevation_rad, azimuth_rad)``: ``ranges_m`` is float32
    ``(channels, columns)`` in metres with NaN where the beam has no return within
    ``MAX_RANGE_M``; the angle tables are those of :func:`beam_angles`.
    """
    if channels < 1 or columns < 1:
        raise ValueError(f"scan grid must be at least 1x1, got {channels}x{columns}")
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in _scene_meshes(rng):
        scene.add_triangles(mesh)
    elevation, azimuth = beam_angles(channels, columns)
    ce = np.cos(elevation)[:, None]
    dirs = np.stack([ce * np.cos(azimuth)[None, :], ce * np.sin(azimuth)[None, :],
                     np.broadcast_to(np.sin(elevation)[:, None], (channels, columns))], axis=-1)
    rays = np.concatenate([np.zeros_like(dirs), dirs], axis=-1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
    ranges = hit + rng.normal(0.0, NOISE_SIGMA_M, size=hit.shape)
    ranges[~np.isfinite(hit) | (hit > MAX_RANGE_M)] = np.nan
    return np.maximum(ranges, 0.0).astype(np.float32), elevation, azimuth
