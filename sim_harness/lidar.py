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
one multithreaded ``cast_rays`` call (:class:`LidarCaster`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from proto.scan import BodySize, SensorModel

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
class Mesh:
    """A triangle mesh of one object in the world frame, with its name and reflectivity."""

    name: str
    vertices_m: np.ndarray
    triangles: np.ndarray
    reflectivity: float = 1.0


def box_mesh(name: str, x_m: float, y_m: float, yaw_rad: float, length_m: float, width_m: float,
             height_m: float, z0_m: float = 0.0, reflectivity: float = 1.0) -> Mesh:
    """A yawed box standing on ``z0_m``."""
    sx = np.array([-1, 1, 1, -1, -1, 1, 1, -1]) * length_m / 2
    sy = np.array([-1, -1, 1, 1, -1, -1, 1, 1]) * width_m / 2
    sz = np.array([0, 0, 0, 0, 1, 1, 1, 1]) * height_m + z0_m
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    v = np.stack([x_m + c * sx - s * sy, y_m + s * sx + c * sy, sz], axis=1)
    f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return Mesh(name, v, f, reflectivity)


def cylinder_mesh(name: str, x_m: float, y_m: float, radius_m: float, height_m: float,
                  sides: int = 24, reflectivity: float = 1.0) -> Mesh:
    """A vertical prism with ``sides`` faces approximating a cylinder standing on the ground."""
    a = 2 * math.pi * np.arange(sides) / sides
    ring = np.stack([x_m + radius_m * np.cos(a), y_m + radius_m * np.sin(a)], axis=1)
    v = np.concatenate([np.c_[ring, np.zeros(sides)], np.c_[ring, np.full(sides, height_m)],
                        [[x_m, y_m, 0.0], [x_m, y_m, height_m]]])
    i = np.arange(sides)
    j = (i + 1) % sides
    side = np.concatenate([np.stack([i, j, j + sides], 1), np.stack([i, j + sides, i + sides], 1)])
    caps = np.concatenate([np.stack([np.full(sides, 2 * sides), j, i], 1),
                           np.stack([np.full(sides, 2 * sides + 1), i + sides, j + sides], 1)])
    return Mesh(name, v, np.concatenate([side, caps]), reflectivity)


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


class CastScene:
    """One tick's ray-casting scene: static map plus dynamic meshes, with object bookkeeping."""

    def __init__(self, static, dynamic_meshes: list[Mesh]) -> None:
        sv, sf, s_owner, s_refl, s_names = static
        dv, df, d_owner, d_refl, d_names = _merge(dynamic_meshes, len(s_names))
        self.names: tuple[str, ...] = s_names + d_names
        self.owner = np.concatenate([s_owner, d_owner])
        self.refl = np.concatenate([s_refl, d_refl])
        self.scene = o3d.t.geometry.RaycastingScene()
        self.dynamic_id = -1
        if len(sf):
            self.scene.add_triangles(o3d.core.Tensor(sv), o3d.core.Tensor(sf))
        if len(df):
            self.dynamic_id = self.scene.add_triangles(o3d.core.Tensor(dv), o3d.core.Tensor(df))
        self.offset = len(sf)
        self.ground_refl = 1.0

    def first_hit(self, origins: np.ndarray, dirs: np.ndarray, nthreads: int = 0):
        """Distance to the first hit (inf: none), owning triangle index and object index (-1)."""
        rays = np.concatenate([np.broadcast_to(origins, dirs.shape), dirs], axis=-1).reshape(-1, 6)
        return self.cast_rays(rays, nthreads)

    def cast_rays(self, rays: np.ndarray, nthreads: int = 0):
        """:meth:`first_hit` for an (N, 6) array of rays (origin, unit direction)."""
        rays = np.ascontiguousarray(rays, dtype=np.float32)
        out = self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=nthreads)
        t = out["t_hit"].numpy()
        prim = out["primitive_ids"].numpy().astype(np.int64)
        tri = np.where(out["geometry_ids"].numpy() == self.dynamic_id, prim + self.offset, prim)
        hit = np.isfinite(t)
        tri = np.where(hit, tri, 0)
        obj = np.where(hit, self.owner[tri] if len(self.owner) else -1, -1)
        return t, tri, obj


#: Height of the horizontal probe rays that find each column's nearest footprint [m].
PROBE_Z_M = 0.02


class LidarCaster:
    """Casts many sensors' scans against a static scene plus this tick's dynamic meshes.

    The static meshes are merged once; :meth:`scene` builds a fresh ``RaycastingScene`` from
    the cached static arrays and the merged dynamic triangles (a few hundred: well under a
    millisecond), and :meth:`cast` casts every sensor's rays in one multithreaded call.

    Analytic ground (exact): with ``ground_index`` naming the flat ground mesh (top at
    z = 0), the ground is not put into the ray-casting scene (its huge triangles slow every
    ray down) but intersected in closed form, and the nearer of the two hits wins. And as
    every other mesh stands on the ground (vertical extrusions from z = 0, as
    :func:`box_mesh` and :func:`cylinder_mesh` build them), a ray can only meet an object
    where its horizontal projection crosses that object's footprint: one horizontal probe
    ray per column just above the ground finds the nearest footprint along that azimuth,
    and a downward ray whose ground point is nearer than that is not cast at all.
    """

    def __init__(self, static_meshes: list[Mesh], ground_index: int | None = None) -> None:
        self._ground = ground_index
        self._ground_refl = 1.0
        if ground_index is not None:
            g = static_meshes[ground_index]
            self._ground_refl = g.reflectivity
            static_meshes = list(static_meshes)
            static_meshes[ground_index] = Mesh(g.name, np.zeros((0, 3)), np.zeros((0, 3), np.int64), g.reflectivity)
        self._static = _merge(static_meshes, 0)
        self._cache: dict[int, tuple] = {}

    def scene(self, dynamic_meshes: list[Mesh]) -> CastScene:
        return CastScene(self._static, dynamic_meshes)

    def cast(self, scene: CastScene | list[Mesh], requests: list[SensorRequest],
             rng: np.random.Generator, nthreads: int = 0) -> list[LidarScan]:
        """One scan per request; ``scene`` is a :class:`CastScene` or this tick's dynamic meshes."""
        if not isinstance(scene, CastScene):
            scene = self.scene(scene)
        if not requests:
            return []
        pre = [self._static_part(r) for r in requests]
        culled = [np.zeros(r.skip_m.size, bool) for r in requests]
        if self._ground is not None:
            probes = np.concatenate([self._probe_rays(r) for r in requests])
            t_p, _, _ = scene.cast_rays(probes, nthreads)
            start = 0
            for k, (p, r) in enumerate(zip(pre, requests)):
                w = r.cfg.columns
                d2 = r.probe_skip_m + t_p[start:start + w]
                start += w
                culled[k] = p["ground_ok"] & (p["g_h"] < np.tile(d2 - 1e-3, r.cfg.channels))
        sels = [np.flatnonzero(~c) for c in culled]
        rays = np.empty((sum(x.size for x in sels), 6), np.float32)
        start = 0
        for r, sel in zip(requests, sels):
            dw = world_directions(r.dirs.reshape(-1, 3)[sel], r.yaw_rad)
            skip = r.skip_m.reshape(-1)[sel]
            block = rays[start:start + sel.size]
            block[:, 0] = r.x_m + dw[:, 0] * skip
            block[:, 1] = r.y_m + dw[:, 1] * skip
            block[:, 2] = r.z_m + dw[:, 2] * skip
            block[:, 3:] = dw
            start += sel.size
        t_c, tri_c, obj_c = scene.cast_rays(rays, nthreads)
        scene.ground_refl = self._ground_refl
        scans, start = [], 0
        ground = -1 if self._ground is None else self._ground
        for p, r, sel, cul in zip(pre, requests, sels, culled):
            rng_max = r.cfg.range
            tc = t_c[start:start + sel.size] + r.skip_m.reshape(-1)[sel]
            tri_s = tri_c[start:start + sel.size]
            obj_s = obj_c[start:start + sel.size]
            start += sel.size
            if self._ground is not None:
                tg = p["t_g"][sel]
                gsel = p["ground_ok"][sel] & (tg < tc)
                tc = np.where(gsel, tg, tc)
                tri_s = np.where(gsel, -1, tri_s)
                obj_s = np.where(gsel, ground, obj_s)
                ci = np.flatnonzero(cul & (p["t_g"] <= rng_max))
            else:
                ci = np.zeros(0, np.int64)
            keep = tc <= rng_max
            idx = np.concatenate([ci, sel[keep]])
            dist = np.concatenate([p["t_g"][ci] if ci.size else np.zeros(0), tc[keep]])
            tri = np.concatenate([np.full(ci.size, -1, np.int64), tri_s[keep]])
            obj = np.concatenate([np.full(ci.size, ground, np.int64), obj_s[keep]])
            scans.append(_finish(r, idx, dist, tri, obj, scene, rng))
        return scans

    def _static_part(self, r: SensorRequest) -> dict:
        """Yaw-independent ground geometry of a sensor's rays (cached per ray table)."""
        key = id(r.skip_m)
        hit = self._cache.get(key)
        if hit is not None and hit[0] is r.skip_m and hit[1] == r.z_m:
            return hit[2]
        dz = r.dirs.reshape(-1, 3)[:, 2].astype(np.float64)
        down = dz < -1e-9
        with np.errstate(divide="ignore"):
            t_g = np.where(down, r.z_m / -dz, np.inf)
        part = {"t_g": t_g, "g_h": t_g * r.horizontal_norm, "ground_ok": down & (t_g > r.skip_m.reshape(-1))}
        self._cache[key] = (r.skip_m, r.z_m, part)
        return part

    def _probe_rays(self, r: SensorRequest) -> np.ndarray:
        az = r.cfg.azimuth_start_rad + r.cfg.azimuth_step_rad * np.arange(r.cfg.columns) + r.yaw_rad
        probe = np.zeros((r.cfg.columns, 6), np.float32)
        probe[:, 0] = r.x_m + np.cos(az) * r.probe_skip_m
        probe[:, 1] = r.y_m + np.sin(az) * r.probe_skip_m
        probe[:, 2] = PROBE_Z_M
        probe[:, 3] = np.cos(az)
        probe[:, 4] = np.sin(az)
        return probe


def world_directions(dirs_sensor: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Rotate sensor-frame directions (..., 3) by the sensor yaw into the world frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    d = dirs_sensor
    out = np.empty(d.shape, dtype=d.dtype)
    out[..., 0] = c * d[..., 0] - s * d[..., 1]
    out[..., 1] = s * d[..., 0] + c * d[..., 1]
    out[..., 2] = d[..., 2]
    return out


def _merge(meshes: list[Mesh], first_index: int):
    if not meshes:
        return (np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32), np.zeros(0, np.int32),
                np.zeros(0), ())
    vs, fs, own, refl, base = [], [], [], [], 0
    for k, m in enumerate(meshes):
        vs.append(m.vertices_m)
        fs.append(m.triangles + base)
        base += len(m.vertices_m)
        own.append(np.full(len(m.triangles), first_index + k, np.int32))
        refl.append(np.full(len(m.triangles), m.reflectivity))
    return (np.concatenate(vs).astype(np.float32), np.concatenate(fs).astype(np.uint32),
            np.concatenate(own), np.concatenate(refl), tuple(m.name for m in meshes))


def _finish(r: SensorRequest, idx: np.ndarray, dist: np.ndarray, tri: np.ndarray, obj: np.ndarray,
            scene: CastScene, rng: np.random.Generator) -> LidarScan:
    """Returns within range (flat beam ``idx``, distance, triangle (-1: ground), object):
    drop-off (general, then intensity) and range noise along the ray, into a LidarScan."""
    cfg = r.cfg
    shape = r.skip_m.shape
    d = dist.astype(np.float32)
    ti = tri
    if len(scene.refl):
        rho = scene.refl.astype(np.float32)[np.maximum(ti, 0)]
        rho[ti < 0] = scene.ground_refl
    else:
        rho = np.full(idx.size, scene.ground_refl, np.float32)
    intensity = rho * np.exp(np.float32(-cfg.atmosphere_attenuation_rate) * d)
    keep = None
    if cfg.dropoff_general_rate > 0:
        keep = rng.random(idx.size, dtype=np.float32) >= cfg.dropoff_general_rate
    low = np.flatnonzero(intensity <= cfg.dropoff_intensity_limit)
    if cfg.dropoff_zero_intensity > 0 and low.size:
        keep = np.ones(idx.size, bool) if keep is None else keep
        limit = max(cfg.dropoff_intensity_limit, 1e-9)
        p_keep = 1.0 - cfg.dropoff_zero_intensity * (1.0 - intensity[low] / limit)
        keep[low] &= rng.random(low.size, dtype=np.float32) < p_keep
    if keep is not None:
        idx, d, intensity, obj = idx[keep], d[keep], intensity[keep], obj[keep]
    noise = rng.standard_normal(idx.size, dtype=np.float32)
    np.clip(noise, -NOISE_CLIP_SIGMAS, NOISE_CLIP_SIGMAS, out=noise)
    noise *= np.float32(cfg.noise_stddev)
    n = r.skip_m.size
    ranges = np.full(n, np.nan, np.float32)
    ranges[idx] = np.maximum(d + noise, 0.0)
    oid = np.full(n, -1, np.int32)
    oid[idx] = obj
    inten = np.full(n, np.nan, np.float32)
    inten[idx] = intensity
    return LidarScan(ranges.reshape(shape), oid.reshape(shape), inten.reshape(shape), scene.names)


def scan_points_sensor(ranges_m: np.ndarray, cfg: LidarConfig) -> np.ndarray:
    """Sensor-frame points (N, 3) of the finite returns of an organised scan."""
    d = ray_directions(cfg)
    ok = np.isfinite(ranges_m)
    return (d[ok] * ranges_m[ok][:, None]).astype(np.float64)
