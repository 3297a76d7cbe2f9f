"""Spinning LiDAR on open3d's ``RaycastingScene`` (CARLA ``sensor.lidar.ray_cast`` semantics).

The paper's observation model (section 3.A): beam i has range s^r_i, azimuth s^a_i and
elevation s^phi_i; the scan S is organised here as (channels x columns) ranges with NaN for
no return. Parameters follow CARLA: ``channels``, ``range``, ``upper_fov``/``lower_fov``
[deg], ``horizontal_resolution`` [deg] (or ``points_per_second`` with
``rotation_frequency``), ``noise_stddev`` applied along the ray, ``dropoff_general_rate``
and the intensity drop-off (``atmosphere_attenuation_rate``, ``dropoff_intensity_limit``,
``dropoff_zero_intensity``): intensity I = reflectivity * exp(-a d); a return with
I <= limit survives with probability 1 - zero * (1 - I / limit). ``reflectivity`` per
object (1.0 by default) is this harness's addition; it is how an adversarial object can be
sparse.

The vehicle's own body is never hit by its own rays: each ray starts where it leaves the own
body box (a per-sensor constant, :func:`own_body_skip_m`). All vehicles' rays are cast in
one multithreaded ``cast_rays`` call (:class:`sim_harness.raycast.LidarCaster`, also
importable from here); the meshes are in :mod:`sim_harness.meshes`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from proto.scan import BodySize, SensorModel
from sim_harness.meshes import Mesh, box_mesh, cylinder_mesh  # noqa: F401  (re-exported)

#: Beyond this many sigmas the range noise is clipped, so ``noise_bound_m`` is a true bound.
NOISE_CLIP_SIGMAS = 3.0


@dataclass(frozen=True)
class LidarConfig:
    """One vehicle's LiDAR; angles in degrees as in CARLA, lengths in metres."""

    channels: int = 32
    upper_fov: float = 10.0
    lower_fov: float = -30.0
    horizontal_resolution: float | None = 0.2
    points_per_second: float | None = None
    rotation_frequency: float | None = None
    range: float = 50.0
    height: float = 1.8
    noise_stddev: float = 0.02
    dropoff_general_rate: float = 0.0
    dropoff_intensity_limit: float = 0.8
    dropoff_zero_intensity: float = 0.4
    atmosphere_attenuation_rate: float = 0.004

    def __post_init__(self) -> None:
        if not (isinstance(self.channels, int) and 1 <= self.channels <= 256):
            raise ValueError(f"channels must be an integer in [1, 256], got {self.channels!r}")
        if not (-90.0 <= self.lower_fov < self.upper_fov <= 90.0) and not (
                self.channels == 1 and self.lower_fov == self.upper_fov):
            raise ValueError(f"need -90 <= lower_fov < upper_fov <= 90, got {self.lower_fov}, {self.upper_fov}")
        by_res = self.horizontal_resolution is not None
        by_pps = self.points_per_second is not None or self.rotation_frequency is not None
        if by_res == by_pps:
            raise ValueError("give either horizontal_resolution or points_per_second with rotation_frequency")
        if by_pps and (not self.points_per_second or not self.rotation_frequency
                       or self.points_per_second <= 0 or self.rotation_frequency <= 0):
            raise ValueError("points_per_second and rotation_frequency must both be positive")
        if by_res and not (0.01 <= self.horizontal_resolution <= 45.0):
            raise ValueError(f"horizontal_resolution must be in [0.01, 45] deg, got {self.horizontal_resolution}")
        if not 1 <= self.columns <= 8192:
            raise ValueError(f"the scan would have {self.columns} columns; allowed 1..8192")
        if not (0.5 <= self.range <= 1000.0):
            raise ValueError(f"range must be in [0.5, 1000] m, got {self.range}")
        if not (0.1 <= self.height <= 10.0):
            raise ValueError(f"height must be in [0.1, 10] m, got {self.height}")
        if not (0.0 <= self.noise_stddev <= 1.0):
            raise ValueError(f"noise_stddev must be in [0, 1] m, got {self.noise_stddev}")
        for n in ("dropoff_general_rate", "dropoff_intensity_limit", "dropoff_zero_intensity"):
            if not (0.0 <= getattr(self, n) <= 1.0):
                raise ValueError(f"{n} must be in [0, 1], got {getattr(self, n)}")
        if not (0.0 <= self.atmosphere_attenuation_rate <= 1.0):
            raise ValueError("atmosphere_attenuation_rate must be in [0, 1] 1/m")

    @property
    def columns(self) -> int:
        """Columns of one revolution (CARLA: points_per_second / (rotation_frequency * channels))."""
        if self.horizontal_resolution is not None:
            return int(round(360.0 / self.horizontal_resolution))
        return int(round(self.points_per_second / (self.rotation_frequency * self.channels)))

    @property
    def elevation_rad(self) -> np.ndarray:
        """Channel elevations, top channel first [rad]."""
        return np.deg2rad(np.linspace(self.upper_fov, self.lower_fov, self.channels))

    @property
    def azimuth_start_rad(self) -> float:
        return -math.pi

    @property
    def azimuth_step_rad(self) -> float:
        return 2.0 * math.pi / self.columns


def sensor_model(cfg: LidarConfig, pose_position_stddev_m: float = 0.0,
                 pose_yaw_stddev_rad: float = 0.0) -> SensorModel:
    """The wire ``SensorModel`` of a config; the noise bound zeta_n is 3 sigma (clipped noise)."""
    return SensorModel(cfg.elevation_rad, cfg.azimuth_start_rad, cfg.azimuth_step_rad, cfg.columns,
                       float(cfg.range), NOISE_CLIP_SIGMAS * cfg.noise_stddev,
                       pose_position_stddev_m, pose_yaw_stddev_rad)


def ray_directions(cfg: LidarConfig) -> np.ndarray:
    """Unit ray directions in the sensor frame (x forward, y left, z up), shape (C, W, 3)."""
    el = cfg.elevation_rad[:, None]
    az = (cfg.azimuth_start_rad + cfg.azimuth_step_rad * np.arange(cfg.columns))[None, :]
    return np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                                        np.sin(el)), axis=-1)


def own_body_skip_m(cfg: LidarConfig, body: BodySize) -> np.ndarray:
    """Distance along each ray to where it leaves the own body box (0: never enters), (C, W).

    The sensor sits above the body centre at ``cfg.height``; the body box spans
    +-length/2, +-width/2 and z in [0, body height] in the body frame.
    """
    d = ray_directions(cfg)
    origin = np.array([0.0, 0.0, cfg.height])
    lo = np.array([-body.length_m / 2, -body.width_m / 2, 0.0])
    hi = np.array([body.length_m / 2, body.width_m / 2, body.height_m])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - origin) / d
        t2 = (hi - origin) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (tmax >= np.maximum(tmin, 0.0)) & np.isfinite(tmax)
    return np.where(hit, tmax + 1e-3, 0.0)


@dataclass(frozen=True)
class SensorRequest:
    """One scan to cast: config, true sensor pose (x, y, z, yaw) and the own-body skip."""

    cfg: LidarConfig
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    skip_m: np.ndarray
    dirs: np.ndarray
    probe_skip_m: np.ndarray | None = None
    """(W,) where a horizontal ray from the sensor axis leaves the own footprint [m]."""

    @property
    def horizontal_norm(self) -> np.ndarray:
        """(C*W,) cos(elevation) of each ray (its horizontal length per unit length)."""
        return np.repeat(np.cos(self.cfg.elevation_rad), self.cfg.columns)


@dataclass(frozen=True, eq=False)
class LidarScan:
    """A cast scan: ranges (C, W) float32 NaN = no return, hit object index (-1 none),
    intensity, and the object names the indices refer to (ground truth, like CARLA's
    semantic LiDAR)."""

    ranges_m: np.ndarray
    object_index: np.ndarray
    intensity: np.ndarray
    object_names: tuple[str, ...]

    def object_ids(self) -> np.ndarray:
        """Object name per beam ('' for no return), (C, W) array of str."""
        names = np.array(list(self.object_names) + [""], dtype=object)
        return names[self.object_index]


def make_request(cfg: LidarConfig, body: BodySize, x_m: float, y_m: float, yaw_rad: float) -> SensorRequest:
    """A request for a sensor mounted above the body centre (x, y) at ``cfg.height``."""
    az = cfg.azimuth_start_rad + cfg.azimuth_step_rad * np.arange(cfg.columns)
    with np.errstate(divide="ignore"):
        probe = np.minimum(body.length_m / 2 / np.abs(np.cos(az)), body.width_m / 2 / np.abs(np.sin(az)))
    return SensorRequest(cfg, x_m, y_m, cfg.height, yaw_rad, own_body_skip_m(cfg, body),
                         ray_directions(cfg).astype(np.float32), probe + 1e-3)


def scan_points_sensor(ranges_m: np.ndarray, cfg: LidarConfig) -> np.ndarray:
    """Sensor-frame points (N, 3) of the finite returns of an organised scan."""
    d = ray_directions(cfg)
    ok = np.isfinite(ranges_m)
    return (d[ok] * ranges_m[ok][:, None]).astype(np.float64)


def __getattr__(name: str):
    """Re-export of :mod:`sim_harness.raycast` (imported lazily: it imports this module)."""
    if name in ("LidarCaster", "CastScene", "world_directions", "PROBE_Z_M"):
        from sim_harness import raycast
        return getattr(raycast, name)
    raise AttributeError(f"module 'sim_harness.lidar' has no attribute {name!r}")
